"""Depth camera: analytic distances for one building, FOV edges, maximum range, brute-force agreement."""

from __future__ import annotations

import math

import numpy as np
import pytest
from vision_bruteforce import brute_force_rays

from ecaaf.config import Scenario, VisionConfig, scenario_from_dict
from ecaaf.errors import ConfigError, InputError
from ecaaf.geometry.raycast import KIND_EXIT, KIND_GROUND, KIND_NONE, KIND_ROOF, KIND_WALL
from ecaaf.vision.camera import DepthCamera


def cam(**kw: object) -> DepthCamera:
    base = {"width_px": 5, "height_px": 3, "pitch_deg": 0.0}
    base.update(kw)
    return DepthCamera(VisionConfig(**base))  # type: ignore[arg-type]


def test_centre_ray_hits_the_wall_at_the_analytic_distance(one_building) -> None:
    f = cam().render(one_building, np.array([10.25, 50.5, 10.0]), 0.0)
    assert f.kind[1, 2] == KIND_WALL
    assert f.range_m[1, 2] == pytest.approx(40.0 - 10.25, abs=1e-12)
    np.testing.assert_allclose(f.hit_m[1, 2], [40.0, 50.5, 10.0], atol=1e-12)
    assert (f.hit_ix[1, 2], f.hit_iy[1, 2]) == (40, 50)  # the wall belongs to the building's cell


def test_bottom_fov_edge_hits_the_ground_at_twice_the_altitude(one_building) -> None:
    # bottom row looks fov_v/2 = 30 deg down: ground at z / sin(30 deg) = 2 z
    f = cam().render(one_building, np.array([10.25, 50.5, 10.0]), 0.0)
    assert f.kind[2, 2] == KIND_GROUND
    assert f.range_m[2, 2] == pytest.approx(20.0, abs=1e-12)
    np.testing.assert_allclose(f.hit_m[2, 2], [10.25 + 20.0 * math.cos(math.pi / 6), 50.5, 0.0], atol=1e-9)
    # top row looks 30 deg up: nothing above a 20 m building from 10 m within 150 m... but the
    # map (100 m) ends first
    assert f.kind[0, 2] == KIND_EXIT and math.isinf(f.range_m[0, 2])


def test_horizontal_fov_edges(one_building) -> None:
    # yaw 30 deg: column 0 looks 60 deg left = straight +y, onto the wall y = 40;
    # the last column looks 60 deg right = -30 deg, out of the map through y = 0
    f = cam().render(one_building, np.array([50.5, 10.25, 10.0]), math.radians(30.0))
    np.testing.assert_allclose(f.directions[1, 0], [0.0, 1.0, 0.0], atol=1e-12)
    assert f.kind[1, 0] == KIND_WALL
    assert f.range_m[1, 0] == pytest.approx(40.0 - 10.25, abs=1e-9)
    np.testing.assert_allclose(f.directions[1, -1], [math.sqrt(3) / 2, -0.5, 0.0], atol=1e-12)
    assert f.kind[1, -1] == KIND_EXIT and math.isinf(f.range_m[1, -1])
    assert f.trace.length_m.reshape(3, 5)[1, -1] == pytest.approx(10.25 / 0.5, abs=1e-9)


def test_roof_hit_from_above(one_building) -> None:
    # 40 m up, looking +y and 40 deg down: clears the wall top (z = 23.4 m at y = 40) and
    # meets the 20 m roof after (40 - 20) / sin(40 deg)
    f = cam(pitch_deg=-40.0, width_px=1, height_px=1).render(
        one_building, np.array([50.5, 20.25, 40.0]), math.pi / 2
    )
    t = 20.0 / math.sin(math.radians(40.0))
    assert f.kind[0, 0] == KIND_ROOF
    assert f.range_m[0, 0] == pytest.approx(t, abs=1e-9)
    np.testing.assert_allclose(
        f.hit_m[0, 0], [50.5, 20.25 + t * math.cos(math.radians(40.0)), 20.0], atol=1e-9
    )


def test_maximum_range(one_building) -> None:
    pos = np.array([10.25, 50.5, 10.0])
    d = 40.0 - 10.25
    short = cam(max_range_m=d - 1e-6).render(one_building, pos, 0.0)
    assert short.kind[1, 2] == KIND_NONE and math.isinf(short.range_m[1, 2])
    assert np.isnan(short.hit_m[1, 2]).all() and short.hit_ix[1, 2] == -1
    long = cam(max_range_m=d + 1e-6).render(one_building, pos, 0.0)
    assert long.kind[1, 2] == KIND_WALL and long.range_m[1, 2] == pytest.approx(d)


def test_yaw_follows_the_velocity(one_building) -> None:
    c = cam()
    pos = np.array([10.25, 50.5, 10.0])
    a = c.render(one_building, pos, velocity_mps=np.array([0.0, 3.0, 1.0]))
    assert a.yaw_rad == pytest.approx(math.pi / 2)
    np.testing.assert_allclose(a.directions[1, 2], [0.0, 1.0, 0.0], atol=1e-12)
    with pytest.raises(InputError, match="velocity_mps"):
        c.render(one_building, pos, velocity_mps=np.array([0.0, 0.0, 2.0]))
    with pytest.raises(InputError, match="yaw_rad or velocity_mps"):
        c.render(one_building, pos)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_dda_matches_brute_force_on_the_case_study_city(case_city, seed: int) -> None:
    rng = np.random.default_rng(seed)
    c = DepthCamera(VisionConfig(width_px=64, height_px=32, pitch_deg=-25.0))
    for _ in range(4):
        # anywhere: over streets and over roofs, a little to 25 m above what is below
        ix, iy = rng.integers(case_city.shape[0]), rng.integers(case_city.shape[1])
        z = case_city.heights_m[ix, iy] + rng.uniform(0.5, 25.0)
        pos = np.array([ix + rng.random(), iy + rng.random(), z])
        yaw = rng.uniform(-math.pi, math.pi)
        f = c.render(case_city, pos, yaw)
        r_bf, k_bf, p_bf = brute_force_rays(
            case_city.boxes, case_city.size_m, pos, f.directions, c.cfg.max_range_m
        )
        np.testing.assert_array_equal(f.kind.ravel(), k_bf)
        np.testing.assert_allclose(f.range_m.ravel(), r_bf, rtol=0, atol=1e-9)
        np.testing.assert_allclose(f.hit_m.reshape(-1, 3), p_bf, rtol=0, atol=1e-9)


@pytest.mark.parametrize(
    ("pos", "msg"),
    [
        ((-1.0, 50.0, 10.0), "outside the map"),
        ((50.0, 100.5, 10.0), "outside the map"),
        ((50.0, 50.0, 10.0), "inside a building"),
        ((10.0, 10.0, 0.0), "below the ground"),
        ((10.0, float("nan"), 10.0), "finite"),
    ],
)
def test_bad_poses(one_building, pos, msg: str) -> None:
    with pytest.raises(InputError, match=f"position_m.*{msg}|{msg}"):
        cam().render(one_building, np.array(pos), 0.0)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("fov_h_deg", 180.0),
        ("fov_h_deg", 0.0),
        ("fov_v_deg", -10.0),
        ("width_px", 0),
        ("height_px", -3),
        ("max_range_m", 0.0),
        ("max_range_m", -5.0),
        ("frame_bits", 0.0),
    ],
)
def test_bad_camera_config_names_the_field(field: str, value: float) -> None:
    with pytest.raises(ConfigError, match=rf"^vision\.{field}:"):
        scenario_from_dict({"vision": {field: value}})


@pytest.mark.parametrize(
    ("field", "value"),
    [("fov_h_deg", 190.0), ("fov_v_deg", 0.0), ("width_px", 0), ("max_range_m", -1.0), ("frame_bits", 0.0)],
)
def test_unvalidated_config_is_still_rejected(field: str, value: float) -> None:
    cfg = VisionConfig.model_construct(**{**Scenario().vision.model_dump(), field: value})
    with pytest.raises(InputError, match=rf"vision\.{field}"):
        DepthCamera(cfg)


def test_per_ray_kernel_matches_brute_force_for_arbitrary_rays(case_city) -> None:
    from ecaaf.geometry.raycast import cast_rays

    rng = np.random.default_rng(11)
    street = np.argwhere(case_city.heights_m == 0)
    for _ in range(3):
        ix, iy = street[rng.integers(len(street))]
        pos = np.array([ix + rng.random(), iy + rng.random(), rng.uniform(12.0, 50.0)])
        d = rng.normal(size=(3000, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        tr = cast_rays(case_city.heights_m, case_city.cell_m, pos, d, 150.0)
        r_bf, k_bf, _ = brute_force_rays(case_city.boxes, case_city.size_m, pos, d, 150.0)
        np.testing.assert_array_equal(tr.kind, k_bf)
        hit = np.isfinite(r_bf)
        np.testing.assert_allclose(tr.length_m[hit], r_bf[hit], rtol=0, atol=1e-9)


def test_column_caster_equals_per_ray_caster_evidence(case_city) -> None:
    from ecaaf.geometry.raycast import cast_rays

    c = DepthCamera(VisionConfig(width_px=48, height_px=24, pitch_deg=-15.0))
    street = np.argwhere(case_city.heights_m == 0)[7000]
    pos = np.array([street[0] + 0.3, street[1] + 0.8, 27.0])
    f = c.render(case_city, pos, 2.1)
    tr = cast_rays(case_city.heights_m, 1.0, pos, f.directions.reshape(-1, 3), c.cfg.max_range_m)
    np.testing.assert_array_equal(f.trace.kind, tr.kind)
    np.testing.assert_array_equal(f.trace.hit_ix, tr.hit_ix)
    a, b = np.argsort(f.trace.cells), np.argsort(tr.cells)
    np.testing.assert_array_equal(f.trace.cells[a], tr.cells[b])
    for name in ("exact_m", "lower_m", "upper_m"):
        np.testing.assert_allclose(getattr(f.trace, name)[a], getattr(tr, name)[b], rtol=0, atol=1e-9)


def test_pitch_beyond_vertical_is_rejected() -> None:
    with pytest.raises(InputError, match=r"vision\.pitch_deg"):
        DepthCamera(VisionConfig.model_construct(**{**VisionConfig().model_dump(), "pitch_deg": -70.0}))


def test_ray_grid_geometry() -> None:
    c = DepthCamera(VisionConfig(width_px=3, height_px=3, pitch_deg=-20.0, fov_h_deg=120.0, fov_v_deg=60.0))
    yaw = 0.4
    d = c.ray_directions(yaw)
    el = np.degrees(np.arcsin(d[..., 2]))
    az = np.degrees(np.arctan2(d[..., 1], d[..., 0]))
    np.testing.assert_allclose(el[:, 1], [10.0, -20.0, -50.0], atol=1e-9)  # rows: top to bottom
    np.testing.assert_allclose(az[1], np.degrees(yaw) + np.array([60.0, 0.0, -60.0]), atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(d, axis=-1), 1.0, atol=1e-12)


@pytest.mark.parametrize("cell_m", [2.5, 4.0])
def test_dda_matches_brute_force_on_coarser_rasters(cell_m: float) -> None:
    from ecaaf.world.city import generate_manhattan

    city = generate_manhattan(Scenario.model_validate({"seed": 4, "area": {"cell_m": cell_m}}))
    rng = np.random.default_rng(4)
    c = DepthCamera(VisionConfig(width_px=64, height_px=32, pitch_deg=-30.0))
    for _ in range(3):
        ix, iy = rng.integers(city.shape[0]), rng.integers(city.shape[1])
        pos = np.array(
            [(ix + rng.random()) * cell_m, (iy + rng.random()) * cell_m, city.heights_m[ix, iy] + 7.0]
        )
        f = c.render(city, pos, rng.uniform(-math.pi, math.pi))
        r_bf, k_bf, _ = brute_force_rays(city.boxes, city.size_m, pos, f.directions, c.cfg.max_range_m)
        np.testing.assert_array_equal(f.kind.ravel(), k_bf)
        np.testing.assert_allclose(f.range_m.ravel(), r_bf, rtol=0, atol=1e-9)


def test_pitch_beyond_vertical_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match=r"^vision: .*pitch_deg"):
        scenario_from_dict({"vision": {"pitch_deg": -70.0, "fov_v_deg": 60.0}})


def test_upward_rays_end_at_maximum_range_before_a_tall_wall() -> None:
    from ecaaf.world.city import City, rasterize_boxes

    boxes = np.array([[40.0, 40.0, 60.0, 60.0, 40.0]])
    tall = City(1.0, rasterize_boxes(boxes, (100, 100), 1.0), boxes)
    # rows look 30, 20, 10 deg up; the wall x = 40 is 29.75 m ahead (horizontally)
    c = DepthCamera(VisionConfig(width_px=1, height_px=3, pitch_deg=20.0, fov_v_deg=20.0, max_range_m=31.0))
    f = c.render(tall, np.array([10.25, 50.5, 10.0]), 0.0)
    ranges = 29.75 / np.cos(np.radians([30.0, 20.0, 10.0]))  # 34.4, 31.7, 30.2 m
    assert ranges[1] > 31.0 > ranges[2]
    assert f.kind[:, 0].tolist() == [KIND_NONE, KIND_NONE, KIND_WALL]
    assert f.range_m[2, 0] == pytest.approx(ranges[2], abs=1e-9)
    assert np.isinf(f.range_m[:2, 0]).all()
