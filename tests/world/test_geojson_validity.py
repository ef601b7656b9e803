"""GeoJSON buildings: only valid polygons (non-zero area, simple), heights within the scenario's
bound, polygons beyond the area clipped with a warning, and a bounding-box prefilter that gives
the same raster as testing every cell centre."""

from __future__ import annotations

import logging
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from matplotlib.path import Path as MplPath

from ecaaf.config import Scenario
from ecaaf.errors import InputError
from ecaaf.world.geojson import parse_city_geojson, ring_problem


def _scenario(size_m: float = 40.0, cell_m: float = 1.0) -> Scenario:
    return Scenario.model_validate({"area": {"size_x_m": size_m, "size_y_m": size_m, "cell_m": cell_m}})


def _fc(*rings_heights: tuple[list, float]) -> dict:
    return {
        "type": "FeatureCollection",
        "features": [
            {
                "type": "Feature",
                "geometry": {"type": "Polygon", "coordinates": [r]},
                "properties": {"height": h},
            }
            for r, h in rings_heights
        ],
    }


@pytest.mark.parametrize(
    ("ring", "problem"),
    [
        # the example: a zero-area footprint became a one-cell wall 20 m high
        ([[10, 10.5], [30, 10.5], [20, 10.5], [10, 10.5]], "zero area"),
        ([[10, 10], [20, 20], [10, 10]], "fewer than 3 distinct positions"),
        ([[5, 5], [5, 5], [5, 5], [5, 5]], "fewer than 3 distinct positions"),
        ([[10, 10], [20, 20], [20, 10], [10, 25], [10, 10]], "two edges cross"),  # bow tie
        ([[0, 0], [4, 0], [4, 4], [2, 0], [0, 4], [0, 0]], "two edges cross"),  # touches its own edge
        ([[0, 0], [6, 0], [6, 6], [3, 6], [3, 9], [3, 6], [0, 6], [0, 0]], "doubles back"),  # a spike
        ([[0, 0], [4, 0], [4, 4], [2, 4], [2, 0], [1, 0], [0, 4], [0, 0]], "two edges cross"),  # overlap
    ],
)
def test_invalid_polygons_are_refused_naming_the_feature(ring: list, problem: str) -> None:
    with pytest.raises(InputError, match=rf"feature 1: the outer ring is not a valid polygon: .*{problem}"):
        parse_city_geojson(_fc(([[1, 1], [3, 1], [3, 3], [1, 1]], 10.0), (ring, 20.0)), _scenario())


def test_valid_concave_polygon_with_a_valid_hole_is_accepted() -> None:
    ell = [[2, 2], [20, 2], [20, 8], [8, 8], [8, 20], [2, 20], [2, 2]]
    city = parse_city_geojson(_fc((ell, 12.0)), _scenario())
    assert np.sum(city.heights_m == 12.0) == 18 * 6 + 6 * 12  # cells whose centres are inside
    bad_hole = {"type": "Polygon", "coordinates": [ell, [[3, 3], [5, 5], [5, 3], [3, 5], [3, 3]]]}
    data = {
        "type": "FeatureCollection",
        "features": [{"type": "Feature", "geometry": bad_hole, "properties": {"height": 5}}],
    }
    with pytest.raises(InputError, match="hole 1 is not a valid polygon"):
        parse_city_geojson(data, _scenario())


def test_heights_must_lie_within_the_scenarios_bound() -> None:
    square = [[1, 1], [5, 1], [5, 5], [1, 5], [1, 1]]
    s = _scenario()
    assert parse_city_geojson(_fc((square, s.city.height_max_m)), s).heights_m.max() == s.city.height_max_m
    for h in (s.city.height_max_m + 0.5, 0.0, -3.0, True):
        with pytest.raises(InputError, match="feature 0"):
            parse_city_geojson(_fc((square, h)), s)


def test_polygons_beyond_the_area_are_clipped_with_one_warning(caplog: pytest.LogCaptureFixture) -> None:
    s = _scenario()
    across = [[30, 30], [50, 30], [50, 50], [30, 50], [30, 30]]  # 10 x 10 m of it inside
    away = [[100, 100], [110, 100], [110, 110], [100, 100]]
    with caplog.at_level(logging.WARNING, logger="ecaaf.world.geojson"):
        city = parse_city_geojson(_fc((across, 9.0), (away, 9.0)), s)
    assert np.sum(city.heights_m == 9.0) == 100 and city.heights_m[30:, 30:].min() == 9.0
    [record] = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert "2 building polygon(s) reach beyond the area" in record.message
    assert "first: feature 0" in record.message and "1 lie wholly outside and are ignored" in record.message


def test_a_base_station_property_must_be_a_number_not_a_boolean() -> None:
    data = {
        "type": "FeatureCollection",
        "features": [
            {
                "type": "Feature",
                "geometry": {"type": "Point", "coordinates": [5, 5]},
                "properties": {"kind": "base_station", "z_m": True},
            }
        ],
    }
    with pytest.raises(InputError, match="'z_m' must be a positive number"):
        parse_city_geojson(data, _scenario())


small_ints = st.integers(min_value=0, max_value=6)
rings = st.lists(st.tuples(small_ints, small_ints), min_size=3, max_size=10)


@settings(max_examples=300, deadline=None)
@given(rings)
def test_plain_python_and_numpy_checks_give_the_same_verdict(ring: list[tuple[int, int]]) -> None:
    """Rings on a 7 x 7 integer grid hit every degenerate case (collinear, touching, repeated)."""
    pts = [(float(x), float(y)) for x, y in ring]
    assert ring_problem(pts, small=1000) == ring_problem(pts, small=0)


def _brute_force_raster(data: dict, s: Scenario) -> np.ndarray:
    """Every cell centre tested against every polygon (the loader before its prefilter)."""
    c = s.area.cell_m
    n = round(s.area.size_x_m / c)
    centres = np.stack(
        np.meshgrid((np.arange(n) + 0.5) * c, (np.arange(n) + 0.5) * c, indexing="ij"), -1
    ).reshape(-1, 2)
    heights = np.zeros(n * n)
    for f in data["features"]:
        inside = MplPath(np.asarray(f["geometry"]["coordinates"][0], float)).contains_points(centres)
        heights[inside] = np.maximum(heights[inside], f["properties"]["height"])
    return heights.reshape(n, n)


@settings(max_examples=25, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(-5, 45), st.floats(-5, 45), st.floats(0.3, 12), st.floats(0.3, 12), st.floats(1, 60)
        ),
        min_size=1,
        max_size=12,
    ),
    st.sampled_from([1.0, 2.0, 0.5]),
)
def test_the_bounding_box_prefilter_gives_the_brute_force_raster(boxes: list, cell_m: float) -> None:
    """Triangles and quadrilaterals anywhere (partly outside too) on three cell sizes."""
    s = _scenario(40.0, cell_m)
    rings = []
    for k, (x, y, w, h, height) in enumerate(boxes):
        ring = (
            [[x, y], [x + w, y + 0.3 * h], [x + 0.6 * w, y + h]]
            if k % 2
            else [[x, y], [x + w, y], [x + w, y + h], [x, y + h]]
        )
        rings.append(([*ring, ring[0]], float(round(height, 1))))
    data = _fc(*rings)
    assert np.array_equal(parse_city_geojson(data, s).heights_m, _brute_force_raster(data, s))


def test_twenty_thousand_polygons_load_in_seconds() -> None:
    """4 ms per polygon before the prefilter (100 000 took > 2 min); a budget 10 x what it takes."""
    s = _scenario(400.0)
    rings = []
    for i in range(200):
        for j in range(100):
            x, y = 2.0 * i, 4.0 * j
            rings.append(
                (
                    [
                        [x + 0.2, y + 0.2],
                        [x + 1.8, y + 0.2],
                        [x + 1.8, y + 3.1],
                        [x + 0.2, y + 3.1],
                        [x + 0.2, y + 0.2],
                    ],
                    10.0 + (i + j) % 9,
                )
            )
    data = _fc(*rings)
    t0 = time.perf_counter()
    city = parse_city_geojson(data, s)
    assert time.perf_counter() - t0 < 30.0
    assert city.building_fraction == pytest.approx(20_000 * 2 * 3 / 400**2)  # 2 x 3 cell centres each
