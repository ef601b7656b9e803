"""Compiled radio-map queries equal the former NumPy implementation bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from ecaaf.config import scenario_from_dict
from ecaaf.errors import InputError
from ecaaf.experiments.endpoints import mission_endpoints
from ecaaf.geometry.los import segment_states
from ecaaf.mapping.explored import ExploredMap
from ecaaf.sim.mission import Mission
from ecaaf.world import build_city

from .radiomap_reference import nearest_state, select
from .test_radiomap import build, explore_frames, small


def _points(rng: np.random.Generator, rm, n: int) -> np.ndarray:
    """Random points plus the awkward ones: grid nodes, half-way ties, the far faces."""
    p = np.column_stack([rng.uniform(rm.x_m[0], rm.x_m[-1], n), rng.uniform(rm.y_m[0], rm.y_m[-1], n),
                         rng.uniform(rm.z_m[0], rm.z_m[-1], n)])  # fmt: skip
    k = n // 4
    p[:k, 0] = rng.choice(rm.x_m, k)
    p[:k, 2] = rng.choice(rm.z_m, k)
    p[k : 2 * k, 1] = rng.choice(rm.y_m[:-1], k) + 0.5 * (rm.y_m[1] - rm.y_m[0])  # rint ties
    p[2 * k : 2 * k + 10, 0] = rm.x_m[-1]
    p[2 * k + 10 : 2 * k + 20, 1] = rm.y_m[-1]
    p[2 * k + 20 : 2 * k + 30, 2] = rm.z_m[-1]
    return p


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_queries_equal_numpy_reference(seed: int) -> None:
    sc, city = small()
    rng = np.random.default_rng(seed)
    explored = ExploredMap.empty(city.shape, city.cell_m, 150.0)
    for _ in explore_frames(rng, city, explored, 12):
        pass
    rm = build(explored, sc, city)
    for b in range(rm.n_bs):  # sticky NLoS directions make `state` differ from `map_state`
        pts = _points(rng, rm, 200)
        rm.apply_csi(b, pts[:40], np.zeros(40, dtype=bool))
    for b in range(rm.n_bs):
        p = _points(rng, rm, 4000)
        q = rm.query_table(b, p)
        ref_state = nearest_state(rm, b, p)
        np.testing.assert_array_equal(q.state, ref_state)
        g, c = select(rm, b, p, ref_state)
        np.testing.assert_array_equal(q.gain_db, g)
        np.testing.assert_array_equal(q.capacity_bps, c)
        e = rm.query(b, p)
        np.testing.assert_array_equal(e.state, rm.exact_state(b, p))
        g, c = select(rm, b, p, e.state)
        np.testing.assert_array_equal(e.gain_db, g)
        np.testing.assert_array_equal(e.capacity_bps, c)
        for k in range(0, 60, 7):  # single points (the serial segment path), also 1-D input
            one = rm.query(b, p[k])
            assert one.state.shape == () and one.gain_db.shape == ()
            assert one.state == e.state[k] and one.gain_db == e.gain_db[k]
            assert one.capacity_bps == e.capacity_bps[k]
        grid = p[:1000].reshape(10, 100, 3)  # shapes are kept
        assert rm.query_table(b, grid).gain_db.shape == (10, 100)
        np.testing.assert_array_equal(rm.query_table(b, grid).gain_db, q.gain_db[:1000].reshape(10, 100))


def test_serial_and_parallel_segment_paths_agree() -> None:
    _sc, city = small()
    rng = np.random.default_rng(3)
    p0 = np.column_stack([rng.uniform(-5, 125, 500), rng.uniform(-5, 105, 500), rng.uniform(0, 40, 500)])
    p1 = np.column_stack([rng.uniform(-5, 125, 500), rng.uniform(-5, 105, 500), rng.uniform(0, 40, 500)])
    H = city.heights_m
    full = segment_states(H, H, 1.0, p0, p1)  # >= SERIAL_SEGMENTS: parallel kernel
    small_calls = np.concatenate(
        [segment_states(H, H, 1.0, p0[k : k + 10], p1[k : k + 10]) for k in range(0, 500, 10)]
    )
    np.testing.assert_array_equal(full, small_calls)


def test_query_table_rejects_bad_points() -> None:
    sc, city = small()
    rm = build(ExploredMap.from_truth(city.heights_m, city.cell_m), sc, city)
    for bad, msg in (([np.nan, 1, 20], "NaN"), ([1, np.inf, 20], "NaN"), ([-1, 1, 20], "outside"),
                     ([1, 1, 9.9], "outside"), ([1, 1, 20, 3], "shape")):  # fmt: skip
        with pytest.raises(InputError, match=msg):
            rm.query_table(0, np.array(bad, dtype=float))
    with pytest.raises(InputError, match="index"):
        rm.query_table(rm.n_bs, np.array([1.0, 1.0, 20.0]))


def _direction_bins_numpy(bs_xyz, xyz, az_bin_deg, el_bin_deg):
    """The vectorised formula ``direction_bins`` computed before it was compiled (reference)."""
    import math

    d = np.asarray(xyz, dtype=np.float64) - bs_xyz
    az = np.degrees(np.arctan2(d[..., 1], d[..., 0])) % 360.0
    el = np.degrees(np.arctan2(d[..., 2], np.hypot(d[..., 0], d[..., 1])))
    n_az, n_el = math.ceil(360.0 / az_bin_deg), math.ceil(180.0 / el_bin_deg)
    ia = np.minimum(np.floor(az / az_bin_deg), n_az - 1).astype(np.int32)
    ie = np.minimum(np.floor((el + 90.0) / el_bin_deg), n_el - 1).astype(np.int32)
    return (ia * n_el + ie).astype(np.int32)


@pytest.mark.parametrize("bins_deg", [(5.0, 5.0), (7.0, 3.0), (360.0, 180.0), (0.7, 1.3)])
def test_direction_bins_equal_the_vectorised_formula(bins_deg: tuple[float, float]) -> None:
    """Compiled CSI direction bins equal the numpy formula: random points, points on the axes
    (azimuth 0 / 90 / 180 / 270 deg, straight above and below, the BS itself), shapes (3,),
    (n, 3) and (a, b, 3)."""
    from ecaaf.mapping.radiomap import direction_bins

    rng = np.random.default_rng(7)
    bs = np.array([150.0, 220.0, 25.0])
    pts = bs + rng.normal(0.0, 100.0, size=(2000, 3))
    axes = np.array([[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1], [0, 0, 0],
                     [-1, -1e-300, 0], [-1, 1e-300, 0], [1, -1e-17, 0]], dtype=float)  # fmt: skip
    pts = np.concatenate([pts, bs + 50.0 * axes])
    for shaped in (pts, pts[:1000].reshape(20, 50, 3), pts[-4]):
        got = direction_bins(bs, shaped, *bins_deg)
        want = _direction_bins_numpy(bs, shaped, *bins_deg)
        assert got.dtype == np.int32 and got.shape == want.shape
        assert np.array_equal(got, want)


def test_tables_version_changes_whenever_the_table_answers_do() -> None:
    """Along an ECAAF mission (map updates, CSI corrections, lazy recomputes): a query_table
    answer at fixed points never changes while ``tables_version`` stays the same."""
    s = scenario_from_dict(
        {
            "seed": 2,
            "area": {"size_x_m": 200.0, "size_y_m": 200.0},
            "mission": {"start_dest_distance_m": 110.0, "time_limit_s": 8.0},
        }
    )
    city = build_city(s)
    start, goal = mission_endpoints(s, city)
    m = Mission(s, city, start, goal, "ecaaf")
    rm = m.strategy.radio_map.radio_map
    rng = np.random.default_rng(2)
    pts = np.column_stack([rng.uniform(0, 200, (400, 2)), rng.uniform(rm.z_m[0], rm.z_m[-1], 400)])
    last = None
    same = changed = 0
    while m.step() is None:
        q = rm.query_table(m.serving, pts)
        answer = (rm.tables_version, q.state.copy(), q.capacity_bps.copy())
        if last is not None and last[0] == answer[0]:
            assert np.array_equal(last[1], answer[1]) and np.array_equal(last[2], answer[2])
            same += 1
        elif last is not None:
            changed += 1
        last = answer
    assert same > 10 and changed > 3
