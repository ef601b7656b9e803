"""SLAM features and explored-map fusion: exactness without noise, consistent shifts with it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from vision_bruteforce import brute_force_rays

from ecaaf.config import VisionConfig
from ecaaf.errors import InputError
from ecaaf.geometry.raycast import KIND_GROUND, KIND_ROOF
from ecaaf.mapping.explored import QUALITY_EDGE, QUALITY_LOCAL, ExploredMap
from ecaaf.vision.camera import DepthCamera
from ecaaf.vision.slam import (
    HEADER_BITS,
    HEIGHT_BITS,
    HEIGHT_QUANTUM_M,
    SlamProcessor,
    elias_gamma_bits,
    feature_message_bits,
)

TOL = HEIGHT_QUANTUM_M / 2 + 1e-9


def loop_poses(city, n_side: int = 4):  # type: ignore[no-untyped-def]
    """A closed square loop along streets at 30 m; yaw along the direction of travel."""
    street_rows = [i for i in range(city.shape[0]) if np.all(city.heights_m[i, :] == 0)]
    # pick two street corridors in x and two in y, a quarter and three quarters across
    xs = [street_rows[len(street_rows) // 4], street_rows[3 * len(street_rows) // 4]]
    street_cols = [j for j in range(city.shape[1]) if np.all(city.heights_m[:, j] == 0)]
    ys = [street_cols[len(street_cols) // 4], street_cols[3 * len(street_cols) // 4]]
    corners = [(xs[0], ys[0]), (xs[1], ys[0]), (xs[1], ys[1]), (xs[0], ys[1])]
    poses = []
    for k in range(4):
        (ax, ay), (bx, by) = corners[k], corners[(k + 1) % 4]
        for s in np.linspace(0, 1, n_side, endpoint=False):
            p = np.array([ax + 0.37 + s * (bx - ax), ay + 0.61 + s * (by - ay), 30.0 + 3.1 * k])
            poses.append((p, np.array([bx - ax, by - ay, 0.0])))
    return poses


@pytest.fixture(scope="module")
def loop_run(case_city):  # type: ignore[no-untyped-def]
    cfg = VisionConfig(width_px=80, height_px=40)
    camera = DepthCamera(cfg)
    slam = SlamProcessor(cfg, "edge", np.random.default_rng(0))
    em = ExploredMap.empty(case_city.shape, case_city.cell_m, 150.0)
    frames = []
    for p, v in loop_poses(case_city):
        f = camera.render(case_city, p, velocity_mps=v)
        em.merge(slam.process(f))
        frames.append(f)
    return em, frames, cfg


def test_fused_map_is_true_where_known_and_bounds_hold_everywhere(case_city, loop_run) -> None:
    em, _, _ = loop_run
    truth = case_city.heights_m
    known = em.known
    assert known.sum() > 1000
    assert np.all(np.abs(em.lower_m[known] - truth[known]) <= TOL)
    assert np.all(em.lower_m[~known] <= truth[~known] + 1e-9)
    assert np.all(em.upper_m[~known] >= truth[~known] - 1e-9)
    # evidence beyond exact cells exists: wall lower bounds and free-space upper bounds
    assert np.any((em.lower_m > 0) & ~known)
    assert np.any((em.upper_m < 150.0) & ~known)


def test_known_cells_equal_an_independent_brute_force_visibility_check(case_city, loop_run) -> None:
    em, frames, cfg = loop_run
    seen = np.zeros(case_city.shape, dtype=bool)
    for f in frames:
        _r, kind, pts = brute_force_rays(
            case_city.boxes, case_city.size_m, f.position_m, f.directions, cfg.max_range_m
        )
        top = (kind == KIND_ROOF) | (kind == KIND_GROUND)
        cx = np.floor(pts[top, 0] / case_city.cell_m).astype(int)
        cy = np.floor(pts[top, 1] / case_city.cell_m).astype(int)
        seen[cx, cy] = True
    np.testing.assert_array_equal(em.known, seen)


def test_merge_reports_exactly_the_changed_cells(case_city) -> None:
    cfg = VisionConfig(width_px=40, height_px=20)
    camera = DepthCamera(cfg)
    slam = SlamProcessor(cfg, "edge", np.random.default_rng(0))
    em = ExploredMap.empty(case_city.shape, case_city.cell_m, 150.0)
    poses = loop_poses(case_city, 2)
    for p, v in poses:
        before = em.copy()
        feats = slam.process(camera.render(case_city, p, velocity_mps=v))
        cx, cy = em.merge(feats)
        diff = (before.lower_m != em.lower_m) | (before.upper_m != em.upper_m)
        got = np.zeros_like(diff)
        got[cx, cy] = True
        np.testing.assert_array_equal(got, diff)
        again = em.merge(feats)
        assert again[0].size == 0  # the same evidence twice changes nothing


def test_features_match_the_camera_cells_and_message_size(case_city) -> None:
    cfg = VisionConfig(width_px=40, height_px=20)
    f = DepthCamera(cfg).render(case_city, loop_poses(case_city)[0][0], 0.3)
    feats = SlamProcessor(cfg, "edge", np.random.default_rng(0)).process(f)
    top = (f.kind == KIND_ROOF) | (f.kind == KIND_GROUND)
    cells = set(zip(f.hit_ix[top].tolist(), f.hit_iy[top].tolist(), strict=True))
    assert cells == set(zip(feats.ix.tolist(), feats.iy.tolist(), strict=True))
    np.testing.assert_allclose(feats.heights_m, case_city.heights_m[feats.ix, feats.iy], atol=TOL)
    # size from the records themselves: gap-coded indices + 18-bit heights, never above fixed 18-bit indices
    flat = [
        feats.ix * 400 + feats.iy,
        feats.lower_ix * 400 + feats.lower_iy,
        feats.free_ix * 400 + feats.free_iy,
    ]
    assert feats.size_bits == feature_message_bits(*flat)
    assert HEADER_BITS + 18 * feats.records < feats.size_bits < HEADER_BITS + (2 * 18 + 1) * feats.records
    assert feats.quality == QUALITY_EDGE
    np.testing.assert_array_equal(feats.pose_m, f.position_m)


def test_message_size_by_hand() -> None:
    e = np.empty(0, dtype=np.int64)
    assert elias_gamma_bits(np.array([1, 2, 3, 4, 7, 8, 1023, 1024])) == 1 + 3 + 3 + 5 + 5 + 7 + 19 + 21
    # cells 0, 1, 2 -> gaps 1, 1, 1 -> 3 bit of index + 3 x 18 bit of height
    assert feature_message_bits(np.array([2, 0, 1]), e, e) == 224 + 3 + 54
    # one cell 159999 in each section: gap 160000 = 2^17.29 -> 2 x 17 + 1 = 35 bit
    one = np.array([159999])
    assert feature_message_bits(one, one, one) == 224 + 3 * (35 + HEIGHT_BITS)
    assert feature_message_bits(e, e, e) == HEADER_BITS


def test_pose_noise_shifts_every_feature_by_the_same_error(one_building) -> None:
    cfg = VisionConfig(width_px=60, height_px=30, pitch_deg=-35.0, pose_noise_m=1.3)
    pos = np.array([50.5, 15.25, 40.0])
    f = DepthCamera(cfg).render(one_building, pos, math.pi / 2)
    feats = SlamProcessor(cfg, "edge", np.random.default_rng(7)).process(f)
    e = np.random.default_rng(7).normal(0.0, 1.3, size=3)
    np.testing.assert_allclose(feats.pose_m - feats.true_pose_m, e)
    # exact heights: the roof (20 m) and the ground, both shifted by e_z (ground clipped at 0)
    expect = {round(max(0.0, e[2]) / HEIGHT_QUANTUM_M), round((20.0 + e[2]) / HEIGHT_QUANTUM_M)}
    got = set(np.rint(feats.heights_m / HEIGHT_QUANTUM_M).astype(int).tolist())
    assert got <= {c + d for c in expect for d in (-1, 0, 1)}
    # roof cells lie inside the shifted footprint, ground cells outside it
    roof = feats.heights_m > 10
    cx = feats.ix + 0.5
    cy = feats.iy + 0.5
    inside = (cx > 40 + e[0] - 1) & (cx < 60 + e[0] + 1) & (cy > 40 + e[1] - 1) & (cy < 60 + e[1] + 1)
    assert np.all(inside[roof])
    hits = f.hit_m[(f.kind == KIND_ROOF)]
    sh = np.floor(hits[:, :2] + e[:2]).astype(int)
    assert set(map(tuple, sh.tolist())) == set(
        zip(feats.ix[roof].tolist(), feats.iy[roof].tolist(), strict=True)
    )


def test_onboard_slam_is_inferior(case_city) -> None:
    cfg = VisionConfig(width_px=80, height_px=40, local_decimation=2, local_max_range_m=40.0)
    p, v = loop_poses(case_city)[0]
    f = DepthCamera(cfg).render(case_city, p, velocity_mps=v)
    edge = SlamProcessor(cfg, "edge", np.random.default_rng(1)).process(f)
    local_cfg = cfg.model_copy(update={"local_pose_noise_m": 0.0})
    local = SlamProcessor(local_cfg, "local", np.random.default_rng(1)).process(f)
    assert local.quality == QUALITY_LOCAL and local.source == "local"
    assert local.records < edge.records and local.size_bits < edge.size_bits
    # noise-free onboard features are a subset of the edge's, and nothing exact beyond 40 m
    edge_cells = set(zip(edge.ix.tolist(), edge.iy.tolist(), strict=True))
    assert set(zip(local.ix.tolist(), local.iy.tolist(), strict=True)) <= edge_cells
    centres = np.stack([local.ix + 0.5, local.iy + 0.5], axis=1)
    assert np.all(np.hypot(*(centres - p[:2]).T) <= 40.0 + 1.0)
    # free-space bounds of the onboard SLAM are still valid bounds of the truth
    h = case_city.heights_m[local.free_ix, local.free_iy]
    assert np.all(local.free_upper_m >= h - 1e-9)
    assert np.all(local.lower_m <= case_city.heights_m[local.lower_ix, local.lower_iy] + 1e-9)


def test_local_exact_height_does_not_overwrite_edge(case_city) -> None:
    cfg = VisionConfig(width_px=40, height_px=20, local_pose_noise_m=3.0)
    p, v = loop_poses(case_city)[0]
    f = DepthCamera(cfg).render(case_city, p, velocity_mps=v)
    em = ExploredMap.empty(case_city.shape, case_city.cell_m, 150.0)
    edge = SlamProcessor(cfg, "edge", np.random.default_rng(1)).process(f)
    em.merge(edge)
    snapshot = em.copy()
    em.merge(SlamProcessor(cfg, "local", np.random.default_rng(2)).process(f))
    kn = snapshot.known
    np.testing.assert_array_equal(em.lower_m[kn], snapshot.lower_m[kn])


def test_merge_rejects_features_of_another_grid(case_city) -> None:
    cfg = VisionConfig(width_px=8, height_px=4)
    p, v = loop_poses(case_city)[0]
    feats = SlamProcessor(cfg, "edge", np.random.default_rng(0)).process(
        DepthCamera(cfg).render(case_city, p, velocity_mps=v)
    )
    with pytest.raises(InputError, match="grid"):
        ExploredMap.empty((10, 10), 1.0, 150.0).merge(feats)


def test_bad_slam_mode() -> None:
    with pytest.raises(InputError, match="mode"):
        SlamProcessor(VisionConfig(), "cloud", np.random.default_rng(0))  # type: ignore[arg-type]


def test_bounds_are_the_analytic_ray_heights(one_building) -> None:
    # one ray 30 deg down along +x from (10.25, 50.5, 40): over the 20 m building's wall top
    # (z = 22.8 m at x = 40), onto its roof at x = 10.25 + 20 / tan 30 = 44.89
    cfg = VisionConfig(width_px=1, height_px=1, pitch_deg=-30.0)
    f = DepthCamera(cfg).render(one_building, np.array([10.25, 50.5, 40.0]), 0.0)
    feats = SlamProcessor(cfg, "edge", np.random.default_rng(0)).process(f)
    tan30 = math.tan(math.radians(30.0))
    assert (feats.ix.tolist(), feats.iy.tolist()) == ([44], [50])
    assert feats.heights_m[0] == pytest.approx(20.0, abs=TOL)
    assert feats.lower_ix.size == 0
    order = np.argsort(feats.free_ix)
    np.testing.assert_array_equal(feats.free_ix[order], np.arange(10, 44))
    assert np.all(feats.free_iy == 50)
    lowest = 40.0 - (np.arange(10, 44) + 1 - 10.25) * tan30  # the ray's height where it leaves each cell
    up = feats.free_upper_m[order]
    assert np.all(up >= lowest - 1e-9) and np.all(up <= lowest + HEIGHT_QUANTUM_M + 1e-9)
    # a horizontal ray at 10 m into the wall x = 40 proves h >= 10 there, and h <= 10 on the way
    cfg0 = VisionConfig(width_px=1, height_px=1, pitch_deg=0.0)
    f0 = DepthCamera(cfg0).render(one_building, np.array([10.25, 50.5, 10.0]), 0.0)
    g = SlamProcessor(cfg0, "edge", np.random.default_rng(0)).process(f0)
    assert (g.lower_ix.tolist(), g.lower_iy.tolist(), g.lower_m.tolist()) == ([40], [50], [10.0])
    assert g.ix.size == 0 and np.all(g.free_upper_m == 10.0)
    em = ExploredMap.empty(one_building.shape, 1.0, 150.0)
    em.merge(g)
    assert em.lower_m[40, 50] == 10.0 and em.upper_m[40, 50] == 150.0
    assert em.upper_m[20, 50] == 10.0 and em.lower_m[20, 50] == 0.0


def test_noisy_evidence_keeps_the_map_consistent(case_city) -> None:
    # contradicting evidence from noisy poses must never produce lower > upper or negative bounds
    cfg = VisionConfig(width_px=40, height_px=20, pose_noise_m=2.0, local_pose_noise_m=4.0)
    camera = DepthCamera(cfg)
    edge = SlamProcessor(cfg, "edge", np.random.default_rng(3))
    local = SlamProcessor(cfg, "local", np.random.default_rng(4))
    em = ExploredMap.empty(case_city.shape, case_city.cell_m, 150.0)
    for k, (p, v) in enumerate(loop_poses(case_city, 3)):
        em.merge((edge if k % 2 else local).process(camera.render(case_city, p, velocity_mps=v)))
        assert np.all(em.lower_m <= em.upper_m)
        assert np.all(em.lower_m >= 0)
    assert em.known.any() and (em.quality == QUALITY_LOCAL).any() and (em.quality == QUALITY_EDGE).any()


def test_carving_from_the_true_pose_reproduces_the_camera_evidence(case_city) -> None:
    # the noisy path re-bins rays in the estimated frame; with zero error it must give back
    # exactly what the camera's own reduction found
    cfg = VisionConfig(width_px=60, height_px=30)
    p, v = loop_poses(case_city)[5]
    f = DepthCamera(cfg).render(case_city, p, velocity_mps=v)
    slam = SlamProcessor(cfg, "edge", np.random.default_rng(0))
    tr, pose = slam._retrace(f, np.zeros(3))
    np.testing.assert_array_equal(pose, p)
    a, b = np.argsort(f.trace.cells), np.argsort(tr.cells)
    np.testing.assert_array_equal(f.trace.cells[a], tr.cells[b])
    for name in ("exact_m", "lower_m", "upper_m"):
        np.testing.assert_allclose(getattr(f.trace, name)[a], getattr(tr, name)[b], rtol=0, atol=1e-9)
