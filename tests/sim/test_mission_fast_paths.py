"""The per-step fast paths of the mission loop reproduce the plain computations bit for bit.

Each fast path (vectorised plan sampling, the link budget without re-validation, the predicted
state without the unused interpolations, the cached map coverage) is compared with the plain
public-function computation it replaces, on random inputs and along real missions: a
simulation result must not change by one bit because a step got cheaper.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ecaaf.comm.link import downlink_capacity_bps, downlink_sinr_db, uplink_capacity_bps
from ecaaf.config import scenario_from_dict
from ecaaf.experiments.endpoints import mission_endpoints
from ecaaf.mapping.explored import ExploredMap
from ecaaf.planning.trajectory import Plan, simulate
from ecaaf.sim import flight
from ecaaf.sim.mission import Mission, _norm3
from ecaaf.sim.trace import TRACE_COLUMNS
from ecaaf.sim.truth import TrueChannel
from ecaaf.sim.wiring import PlanningRadioMap, predicted_state
from ecaaf.vision.camera import DepthCamera
from ecaaf.world import build_city


def _random_plan(rng: np.random.Generator, n: int, dt: float) -> Plan:
    acc = rng.normal(0.0, 2.0, size=(n, 3))
    pos, vel = simulate(rng.uniform(0, 100, 3), rng.normal(0, 3, 3), acc, dt)
    return Plan(0.0, dt, pos, vel, acc, "mpc", True, "", 0.0, 0.0, None)


def _plan_states(plan: Plan, taus_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The vectorised numpy evaluation the mission used before the compiled one (a reference)."""
    n = plan.accel_mps2.shape[0]
    k = np.clip(np.floor(taus_s / plan.dt_s), 0, n).astype(np.intp)
    inside = (k < n)[:, None]
    kk = np.minimum(k, n - 1) if n > 0 else k
    r = (taus_s - k * plan.dt_s)[:, None]
    a = plan.accel_mps2[kk] if n > 0 else np.zeros((k.size, 3))
    moving_p = plan.position_m[kk] + plan.velocity_mps[kk] * r + 0.5 * a * r * r
    moving_v = plan.velocity_mps[kk] + a * r
    return np.where(inside, moving_p, plan.position_m[k]), np.where(inside, moving_v, plan.velocity_mps[k])


def _plan_state(plan: Plan, tau_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The compiled plan state, as the mission calls it."""
    return flight.plan_state(plan.position_m, plan.velocity_mps, plan.accel_mps2, plan.dt_s, tau_s)


def _stop_before_unobserved_reference(
    plan: Plan, tau_s: float, reach_m: float, margin_m: float, a_max: float, upper: np.ndarray, cell_m: float
) -> float:
    """The numpy stop-before-unobserved check the mission used before the compiled one."""
    horizon_s = plan.accel_mps2.shape[0] * plan.dt_s
    taus = np.minimum(tau_s + np.linspace(0.0, horizon_s, 81), horizon_s)
    pts, _ = _plan_states(plan, taus)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    keep = arc <= reach_m
    pts, arc = pts[keep], arc[keep]
    size = np.array(upper.shape) * cell_m
    xy = np.clip(pts[:, :2], 0.0, size)
    ix = np.minimum((xy[:, 0] / cell_m).astype(np.intp), upper.shape[0] - 1)
    iy = np.minimum((xy[:, 1] / cell_m).astype(np.intp), upper.shape[1] - 1)
    here = (ix == ix[0]) & (iy == iy[0])
    unproven = (pts[:, 2] <= upper[ix, iy]) & ~here
    if not unproven.any():
        return math.inf
    d_free = float(arc[int(np.argmax(unproven))]) - margin_m
    return math.sqrt(2 * a_max * max(d_free, 0.0))


@pytest.mark.parametrize("seed", range(40))
def test_stop_before_unobserved_equals_the_numpy_check(seed: int) -> None:
    """The compiled check returns the numpy check's speed bit for bit (random plans over random
    upper-bound rasters, times inside and beyond the horizon, reaches short and long)."""
    rng = np.random.default_rng(100 + seed)
    cell_m = float(rng.choice([1.0, 2.0, 2.5]))
    upper = np.where(rng.random((60, 50)) < rng.uniform(0.05, 0.6), rng.uniform(5.0, 60.0, (60, 50)), 0.0)
    dt = float(rng.choice([0.25, 0.5, 1.0 / 3.0]))
    n = int(rng.integers(0, 30))
    acc = rng.normal(0.0, 2.0, size=(n, 3))
    p0 = np.array([*rng.uniform(0.0, [60 * cell_m, 50 * cell_m]), rng.uniform(10.0, 50.0)])
    pos, vel = simulate(p0, rng.normal(0, 4, 3), acc, dt)
    plan = Plan(0.0, dt, pos, vel, acc, "mpc", True, "", 0.0, 0.0, None)
    hits = 0
    unknown = np.full(upper.shape, 60.0)  # nothing proven free: the first cell left caps the speed
    for raster in (upper, unknown):
        for tau in [0.0, *rng.uniform(0.0, n * dt + 1.0, 12), n * dt]:
            for reach in (0.0, 3.0, 12.0, 30.0, 1e9):
                want = _stop_before_unobserved_reference(plan, float(tau), reach, 2.0, 3.0, raster, cell_m)
                got = flight.stop_before_unobserved_mps(
                    pos, vel, acc, dt, float(tau), reach, 2.0, 3.0, raster, cell_m, 60 * cell_m, 50 * cell_m
                )
                assert got == want, (tau, reach)
                hits += math.isfinite(want)
    assert hits > 0 or n == 0 or not np.abs(vel).max() > 0.1  # some speeds are capped


def test_stop_before_unobserved_reports_a_non_finite_position() -> None:
    nan = np.full((3, 3), np.nan)
    got = flight.stop_before_unobserved_mps(
        nan, nan, np.zeros((2, 3)), 0.5, 0.0, 10.0, 2.0, 3.0, np.zeros((4, 4)), 1.0, 4.0, 4.0
    )
    assert math.isnan(got)


def _scalar_plan_state(plan: Plan, tau_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The plain per-time evaluation the mission used before (the reference)."""
    n = plan.accel_mps2.shape[0]
    k = min(max(math.floor(tau_s / plan.dt_s), 0), n)
    if k >= n:
        return plan.position_m[n].copy(), plan.velocity_mps[n].copy()
    r = tau_s - k * plan.dt_s
    a = plan.accel_mps2[k]
    return plan.position_m[k] + plan.velocity_mps[k] * r + 0.5 * a * r * r, plan.velocity_mps[k] + a * r


@pytest.mark.parametrize("seed", range(20))
def test_plan_states_equal_the_scalar_plan_state(seed: int) -> None:
    rng = np.random.default_rng(seed)
    dt = float(rng.choice([0.1, 0.2, 0.25, 1.0 / 3.0]))
    n = int(rng.integers(1, 60))
    plan = _random_plan(rng, n, dt)
    horizon = n * dt
    # times inside, exactly on stage boundaries, at and beyond the end, and negative
    taus = np.concatenate(
        [
            rng.uniform(0.0, horizon, 200),
            np.arange(n + 1) * dt,
            [horizon, horizon + 1e-12, horizon + 5.0, -0.05, 0.0],
            np.minimum(rng.uniform(0, horizon) + np.linspace(0.0, horizon, 81), horizon),
        ]
    )
    fast, fast_v = _plan_states(plan, taus)
    slow = np.array([_scalar_plan_state(plan, float(t))[0] for t in taus])
    slow_v = np.array([_scalar_plan_state(plan, float(t))[1] for t in taus])
    assert fast.shape == slow.shape
    assert np.array_equal(fast, slow)  # bit for bit, not approximately
    assert np.array_equal(fast_v, slow_v)
    for t in taus[:: max(1, taus.size // 20)]:
        p1, v1 = _plan_state(plan, float(t))
        p0, v0 = _scalar_plan_state(plan, float(t))
        assert np.array_equal(p1, p0) and np.array_equal(v1, v0)


def test_norm3_is_numpy_norm_bit_for_bit() -> None:
    rng = np.random.default_rng(0)
    for v in rng.normal(0.0, 10.0, size=(2000, 3)) * rng.choice([1e-8, 1.0, 1e6], size=(2000, 1)):
        assert _norm3(v) == float(np.linalg.norm(v))
    assert _norm3(np.zeros(3)) == 0.0 and _norm3(np.array([3.0, 4.0, 12.0])) == 13.0


def _scenario(seed: int, shadow: bool = False):
    return scenario_from_dict(
        {
            "seed": seed,
            "area": {"size_x_m": 200.0, "size_y_m": 200.0},
            "mission": {"start_dest_distance_m": 110.0, "time_limit_s": 6.0},
            "radio": {"shadow_fading": shadow},
        }
    )


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_true_link_equals_the_public_link_budget(seed: int) -> None:
    s = _scenario(seed)
    city = build_city(s)
    rng = np.random.default_rng(seed)
    for serving in range(len(city.stations)):
        ch = TrueChannel(s, city, serving, s.rng("t"))
        for _ in range(60):
            p = np.array(
                [*rng.uniform(0.0, 200.0, 2), rng.uniform(s.uav.min_altitude_m, s.uav.max_altitude_m)]
            )
            link = ch.link(p)
            g = link.gain_db
            assert link.uplink_bps == float(uplink_capacity_bps(g[serving], s))
            sinr = float(downlink_sinr_db(g[serving], np.delete(g, serving), s))
            assert link.downlink_sinr_db == sinr
            assert link.downlink_bps == float(downlink_capacity_bps(sinr, s))


def test_shadowed_link_draws_the_same_stream() -> None:
    """With shadow fading the fast path must consume the generator exactly as before."""
    s = _scenario(5, shadow=True)
    city = build_city(s)
    a = TrueChannel(s, city, 0, np.random.default_rng(9))
    b = TrueChannel(s, city, 0, np.random.default_rng(9))
    for z in (25.0, 40.0, 60.0):
        la, lb = a.link(np.array([50.0, 60.0, z])), b.link(np.array([50.0, 60.0, z]))
        assert np.array_equal(la.gain_db, lb.gain_db) and la.uplink_bps == lb.uplink_bps
        assert la.downlink_sinr_db == float(downlink_sinr_db(la.gain_db[0], la.gain_db[1:], s))


@pytest.mark.parametrize("strategy", ["baseline", "ecaaf", "globemap"])
def test_mission_rows_match_the_plain_computations(strategy: str) -> None:
    """Along a real mission: the cached coverage is the map's, the predicted state is the radio
    map's full query state, and each step's link is the public link budget."""
    s = _scenario(2)
    city = build_city(s)
    start, goal = mission_endpoints(s, city)
    m = Mission(s, city, start, goal, strategy)
    rm = getattr(m.strategy, "radio_map", None)
    rows = 0
    while True:
        p_before = m.p.copy()
        reason = m.step()
        rows += 1
        assert m._coverage == m.explored.coverage()
        row = m.trace._rows[-1]
        assert row[list(TRACE_COLUMNS).index("coverage")] == m._coverage
        if isinstance(rm, PlanningRadioMap):
            q = np.clip(p_before.reshape(1, 3), rm._lo, rm._hi)
            assert row[9] == int(rm.radio_map.query(m.serving, q).state[0])
        assert row[9] == predicted_state(m.strategy, m.serving, p_before)
        if reason is not None:
            break
    assert rows > 10
    tr = m.trace.freeze()
    g = [TrueChannel(s, city, m.serving, s.rng("unused")).link(tr.positions_m[k]) for k in range(len(tr))]
    assert np.array_equal(tr["uplink_bps"], [x.uplink_bps for x in g])
    assert math.isfinite(float(tr["coverage"][-1]))


def test_memoised_radio_map_query_equals_a_fresh_one_as_the_map_grows() -> None:
    """ECAAF's planning radio map memoises its last query: along a mission (map updates and CSI
    corrections between replanning steps) a repeated query equals the table query of the moment."""
    s = _scenario(2)
    city = build_city(s)
    start, goal = mission_endpoints(s, city)
    m = Mission(s, city, start, goal, "ecaaf")
    rm = m.strategy.radio_map
    assert isinstance(rm, PlanningRadioMap)
    pts = np.random.default_rng(0).uniform([0.0, 0.0, 10.0], [*city.size_m, 50.0], size=(500, 3))
    hits = 0
    for _ in range(200):
        first = rm.query(m.serving, pts)
        again = rm.query(m.serving, pts.copy())
        hits += again is first
        fresh = rm.radio_map.query_table(m.serving, np.clip(pts, rm._lo, rm._hi))
        for a, b in (
            (again.state, fresh.state),
            (again.gain_db, fresh.gain_db),
            (again.capacity_bps, fresh.capacity_bps),
        ):
            assert np.array_equal(a, b)
        with pytest.raises(ValueError):
            again.capacity_bps[0] = 0.0  # shared arrays are read-only
        if m.step() is not None:
            break
    assert hits > 0


@pytest.mark.parametrize("strategy", ["baseline", "ecaaf", "globemap"])
def test_preflight_field_changes_no_plan(strategy: str) -> None:
    """``OnlinePlanner.prepare`` (run by ``Mission.run`` before take-off) only fills caches: the
    mission flown with it is bit-identical to one whose planner skips it, and its own first
    replanning step gets the pre-flight field back from the cache."""
    s = _scenario(2)
    city = build_city(s)
    start, goal = mission_endpoints(s, city)
    with_prep = Mission(s, city, start, goal, strategy)
    r_with = with_prep.run()
    without = Mission(s, city, start, goal, strategy)
    without.planner.prepare = lambda belief, position_m: 0.0  # type: ignore[method-assign]
    r_without = without.run()
    assert r_with.solver.prepare_field_s > 0.0 and r_without.solver.prepare_field_s == 0.0
    for name in r_with.trace.columns:
        np.testing.assert_array_equal(r_with.trace[name], r_without.trace[name], err_msg=name)
    assert r_with.end_reason == r_without.end_reason


def test_first_replan_reuses_the_preflight_field() -> None:
    """Before the first feature message arrives the belief is the pre-flight one: the first
    replanning step's field is the very object the pre-flight solve cached."""
    s = _scenario(2)
    city = build_city(s)
    start, goal = mission_endpoints(s, city)
    m = Mission(s, city, start, goal, "baseline")
    m.planner.prepare(m.strategy, m.p)
    cached = m.planner.fields.time_to_go_cache["field"]
    m.step()
    assert m.planner.field is cached


def test_coverage_is_the_known_mean_bit_for_bit() -> None:
    """The counted coverage is the float ``known.mean()`` gives, on maps of every fill."""
    rng = np.random.default_rng(4)
    for shape in ((1, 1), (7, 3), (400, 400), (123, 457)):
        for fill in (0.0, 1e-4, 0.3, 0.999, 1.0):
            ex = ExploredMap.empty(shape, 1.0, 60.0)
            known = rng.random(shape) < fill
            ex.lower_m[known] = ex.upper_m[known] = 5.0
            assert ex.coverage() == float(ex.known.mean())


def test_render_hit_points_equal_the_broadcast_formula() -> None:
    """The camera's hit points, built one coordinate at a time, are the (N, 3) broadcast's."""
    s = _scenario(3)
    city = build_city(s)
    cam = DepthCamera(s.vision)
    rng = np.random.default_rng(3)
    for _ in range(8):
        p = np.array([*rng.uniform(5.0, 195.0, 2), 0.0])
        p[2] = float(city.height_at(p[:2])) + rng.uniform(2.0, 40.0)
        f = cam.render(city, p, yaw_rad=float(rng.uniform(-math.pi, math.pi)))
        length = f.trace.length_m.reshape(f.range_m.shape)
        want = np.where(f.hit[:, :, None], p + length[:, :, None] * f.directions, np.nan)
        assert np.array_equal(f.hit_m, want, equal_nan=True) and f.hit.any()


def test_unobserved_bounds_kept_by_merges_equal_a_fresh_computation() -> None:
    """A velocity-commanded mission keeps the unobserved bounds current cell by cell at each
    merge: they are the explored map's ``unobserved_upper_m`` of the moment at every step."""
    s = _scenario(2)
    city = build_city(s)
    start, goal = mission_endpoints(s, city)
    m = Mission(s, city, start, goal, "ecaaf")
    sensed = m.sense()
    merges = 0
    for k in range(120):
        before = m.map_version
        reason, _ = m.act_velocity(sensed, np.array([3.0 * math.cos(k / 9), 3.0 * math.sin(k / 9), 0.2]))
        assert m._unobserved_upper_m is not None
        assert np.array_equal(m._unobserved_upper_m, m.explored.unobserved_upper_m())
        if reason is not None:
            break
        sensed = m.sense()
        merges += m.map_version - before
        assert np.array_equal(m._unobserved_upper_m, m.explored.unobserved_upper_m())
    assert merges > 5
