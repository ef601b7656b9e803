"""The ``ecaaf-plus`` explorers: CSI folded into P(LoS), the expected-interference speed model,
learning from the mission's hook, the camera heading, closed-loop safety with active perception
and the LoS corridor one block off the straight line, found from an empty map."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ecaaf.config import Scenario, scenario_from_dict
from ecaaf.errors import InputError
from ecaaf.mapping.explored import ExploredMap
from ecaaf.mapping.radiomap import direction_bins
from ecaaf.offload.model import OffloadModel
from ecaaf.planning.expected_link import ExpectedLinkSpeeds, SpeedTable, trilinear
from ecaaf.planning.explorer import PLUS_STRATEGIES, CsiOverlay, ExplorerStrategy
from ecaaf.planning.strategies import known_strategies, make_strategy
from ecaaf.sim.metrics import compute_metrics
from ecaaf.sim.mission import Mission
from ecaaf.sim.wiring import strategy_inputs
from ecaaf.world import build_city
from ecaaf.world.city import City, boxes_from_raster, manhattan_layout
from ecaaf.world.stations import BaseStation


def small_scenario(seed: int, **plus: object) -> Scenario:
    """The closed-loop tests' 200 m x 200 m city and 110 m mission (tests/sim/test_mission.py)."""
    return scenario_from_dict(
        {
            "seed": seed,
            "area": {"size_x_m": 200.0, "size_y_m": 200.0},
            "mission": {"start_dest_distance_m": 110.0, "time_limit_s": 90.0},
            "planning": {"plus": plus},
        }
    )


def explorer(s: Scenario, city: City, name: str = "ecaaf-plus", serving: int = 0) -> ExplorerStrategy:
    explored = ExploredMap.empty(city.shape, city.cell_m, prior_max_m=s.city.height_max_m)
    offload = OffloadModel(s.vision, s.offload, s.uav, radio=s.radio)
    st = make_strategy(name, strategy_inputs(name, s, city, serving, explored, offload))
    assert isinstance(st, ExplorerStrategy)
    return st


# -- pieces ------------------------------------------------------------------------------------------
def test_csi_overlay_folds_verdicts_along_their_rays() -> None:
    """An NLoS verdict makes its direction bin NLoS from the UAV's distance on (the blocker lies
    nearer the BS); a LoS verdict makes it LoS up to that distance; proven states stay."""
    bs = np.array([0.0, 0.0, 25.0])
    ov = CsiOverlay(bs, 2.0, 2.0)
    east = lambda d: np.array([d, 0.3, 25.0])  # noqa: E731 -- one azimuth bin, elevation 0
    north = lambda d: np.array([0.3, d, 25.0])  # noqa: E731
    pts = np.stack([east(50.0), east(100.0), east(150.0), north(50.0), north(150.0)])
    assert len(set(direction_bins(bs, pts[:3], 2.0, 2.0))) == 1
    half = np.full(5, 0.5)
    np.testing.assert_array_equal(ov.fold(pts, half), half)  # no verdicts yet
    ov.add(east(100.0), los=False)
    ov.add(north(100.0), los=True)
    np.testing.assert_array_equal(ov.fold(pts, half), [0.5, 0.0, 0.0, 1.0, 0.5])
    proven = np.array([1.0, 1.0, 1.0, 0.0, 0.0])  # the map's proof outranks a verdict
    np.testing.assert_array_equal(ov.fold(pts, proven), proven)
    with pytest.raises(InputError, match="bins must be positive"):
        CsiOverlay(bs, 0.0, 2.0)


def test_trilinear_is_exact_on_linear_functions_and_clamps() -> None:
    x, y, z = np.linspace(0, 40, 11), np.linspace(0, 20, 6), np.array([10.0, 15.0, 30.0, 50.0])
    X, Y, Z = np.meshgrid(x, y, z, indexing="ij")
    tables = np.stack([2 * X - Y + 0.5 * Z, np.ones_like(X)])
    rng = np.random.default_rng(0)
    p = np.column_stack([rng.uniform(0, 40, 200), rng.uniform(0, 20, 200), rng.uniform(10, 50, 200)])
    out = trilinear(x, y, z, tables, p)
    np.testing.assert_allclose(out[0], 2 * p[:, 0] - p[:, 1] + 0.5 * p[:, 2], atol=1e-9)
    np.testing.assert_allclose(out[1], 1.0)
    far = trilinear(x, y, z, tables, np.array([[-5.0, 30.0, 60.0]]))  # clamped to (0, 20, 50)
    assert far[0, 0] == pytest.approx(-20 + 25)


def _speed(c: np.ndarray, sinr: np.ndarray | None, downlink_los: np.ndarray | None = None) -> np.ndarray:
    """1 Mbit frames at 2 frames/m up to 15 m/s, times a delivery probability that rises from 0
    at -5 dB to 1 at +15 dB (steeper in LoS), floored at the onboard 3 m/s."""
    v = np.minimum(15.0, np.asarray(c) / 2e6)
    if sinr is None:
        return v
    width = np.where(np.asarray(downlink_los, dtype=bool), 10.0, 20.0)
    return np.maximum(3.0, v * np.clip((np.asarray(sinr) + 5.0) / width, 0.0, 1.0))


def _sinr(g_serving: np.ndarray, g_int: np.ndarray) -> np.ndarray:
    """46 dBm BSs, full load, noise far below the interference (-200 dBm)."""
    i_mw = np.sum(10.0 ** ((46.0 + np.asarray(g_int)) / 10.0), axis=0)
    return 46.0 + np.asarray(g_serving) - 10.0 * np.log10(i_mw + 1e-20)


def _link_speeds(interference: bool = True) -> ExpectedLinkSpeeds:
    ax = (np.array([0.0, 100.0]), np.array([0.0, 100.0]), np.array([10.0, 50.0]))
    shape = (2, 2, 2)
    cap = (np.full(shape, 24e6), np.full(shape, 12e6))
    g_los = np.stack([np.full(shape, -90.0), np.full(shape, -100.0)])  # BS 0 serves, BS 1 interferes
    g_nlos = np.stack([np.full(shape, -110.0), np.full(shape, -125.0)])
    return ExpectedLinkSpeeds(ax, 0, cap, (g_los, g_nlos), _speed, _sinr, interference)


def test_expected_interference_speeds_by_hand() -> None:
    ls = _link_speeds()
    p = np.array([[50.0, 50.0, 30.0]])
    # interferer surely NLoS: SINR_LoS = -90 + 125 = 35 dB, SINR_NLoS = 15 dB: both delivered.
    v_los, v_nlos = ls.state_speeds_mps(p, np.array([[0.0]]))
    assert v_los[0] == pytest.approx(12.0) and v_nlos[0] == pytest.approx(6.0)
    # surely LoS: -90 + 100 = 10 dB in LoS (p = 1.5 -> 1), -10 dB in NLoS (p = 0 -> onboard 3 m/s).
    v_los, v_nlos = ls.state_speeds_mps(p, np.array([[1.0]]))
    assert v_los[0] == pytest.approx(12.0) and v_nlos[0] == pytest.approx(3.0)
    # half: E[I] = (10^-5.4 + 10^-6.65) / 2 -> SINR_NLoS = -110 + 102.84 dB
    v_half = ls.state_speeds_mps(p, np.array([[0.5]]))[1][0]
    sinr = -110.0 - 10 * math.log10(0.5 * (10**-10.0 + 10**-12.5))
    assert v_half == pytest.approx(max(3.0, 6.0 * min(1.0, (sinr + 5.0) / 20.0)), rel=0.02)
    # monotone: a likelier LoS interferer never raises a speed
    probs = np.linspace(0, 1, 11)[None, :]
    pts = np.repeat(p, 11, axis=0)
    for v in ls.state_speeds_mps(pts, probs):
        assert np.all(np.diff(v) <= 1e-9)
    # without interference prediction: the capacity's speed, no downlink loss
    v_los, v_nlos = _link_speeds(False).state_speeds_mps(p)
    assert (v_los[0], v_nlos[0]) == (pytest.approx(12.0), pytest.approx(6.0))
    with pytest.raises(InputError, match="interferers' P"):
        ls.state_speeds_mps(p)


def test_speed_table_matches_the_model() -> None:
    table = SpeedTable(lambda c, s: _speed(c, s, np.zeros(c.shape, bool)), 30e6)
    rng = np.random.default_rng(1)
    c, s = rng.uniform(0, 30e6, 500), rng.uniform(-30, 50, 500)
    direct = _speed(c, s, np.zeros(500, bool))
    np.testing.assert_allclose(table(c, s), direct, rtol=0.02, atol=0.02)


# -- the belief and the hooks -----------------------------------------------------------------------
@pytest.fixture(scope="module")
def world() -> tuple[Scenario, City]:
    s = small_scenario(3)
    return s, build_city(s)


def test_registry_names_the_ablations(world) -> None:
    s, city = world
    assert set(PLUS_STRATEGIES) <= set(known_strategies())
    made = {n: explorer(s, city, n) for n in PLUS_STRATEGIES}
    assert {n: (m.learn_speed, m.active_perception) for n, m in made.items()} == PLUS_STRATEGIES
    assert made["ecaaf-plus"].planning_config(s.planning) is s.planning  # unset: the paper's weight
    heavier = explorer(small_scenario(3, nlos_weight=2.5), city)
    assert heavier.planning_config(s.planning).nlos_weight == 2.5


def test_belief_is_the_probabilistic_map_and_the_expected_slowness(world) -> None:
    s, city = world
    st = explorer(s, city, "ecaaf-plus-prior")
    pm, b = st.plos_map, st.serving_bs
    rng = np.random.default_rng(2)
    few = np.column_stack([rng.uniform(0, 200, 8), rng.uniform(0, 200, 8), rng.uniform(10, 50, 8)])
    prob = pm.los_probability(b, few)
    np.testing.assert_allclose(st.predicted_nlos(few), 1.0 - prob)
    v_los, v_nlos = st._model_speeds(few)
    w = prob * np.maximum(1 / v_los, 1 / s.uav.max_speed_mps) + (1 - prob) * np.maximum(
        1 / v_nlos, 1 / s.uav.max_speed_mps
    )
    np.testing.assert_allclose(st.predicted_speed_limit_mps(few), 1.0 / w)
    # the field's query (cell centres) reads the tables: the same belief within interpolation
    centres = np.arange(2.0, 200.0, 4.0)  # the field's cell centres
    big = np.stack(np.meshgrid(centres, centres, [20.0], indexing="ij"), axis=-1).reshape(-1, 3)
    table_p = pm.query(b, big).p_los
    np.testing.assert_allclose(st.predicted_nlos(big), 1.0 - table_p, atol=1e-12)
    assert st.predicted_speed_limit_mps(big) is st.predicted_speed_limit_mps(big.copy())  # memoised
    assert np.all(st.predicted_speed_limit_mps(big) <= s.uav.max_speed_mps)


def test_learning_follows_the_measured_limits(world) -> None:
    """Steps in NLoS at 3 m/s (onboard) pull the NLoS speed of that band down to 3 m/s; steps
    without a verdict or with a proven state the verdict contradicts teach nothing wrong."""
    s, city = world
    learner, fixed = explorer(s, city, "ecaaf-plus-speed"), explorer(s, city, "ecaaf-plus-prior")
    bs = learner.csi.bs_xyz_m
    here = bs + np.array([60.0, 60.0, 15.0])
    probe = bs + np.array([62.0, 75.0, 15.0])[None]  # same bands, beyond the measured limit's radius
    assert learner.plos_map.los_probability(learner.serving_bs, probe)[0] < 1.0
    w_before = learner.speed_belief.state_slowness_s_per_m(probe)[1][0]
    for _ in range(5):
        learner.observe_link(here, 3.0, None, 0.1)  # no verdict yet: nothing learnt
    learner.predicted_speed_limit_mps(probe)
    assert learner.speed_belief.weight_s.sum() == 0.0 or learner.plos_map.los_probability(
        learner.serving_bs, here[None]
    )[0] in (0.0, 1.0)
    for st in (learner, fixed):
        for _ in range(3000):  # 300 s of NLoS at 3 m/s
            st.observe_link(here, 3.0, False, 0.1)
    learner.predicted_speed_limit_mps(probe)
    w_after = learner.speed_belief.state_slowness_s_per_m(probe)[1][0]
    assert w_before < 1 / 3.0 and w_after == pytest.approx(1 / 3.0, rel=0.05)
    assert fixed.speed_belief.weight_s.sum() == 0.0  # the prior-only ablation never learns
    # the measured limit rules at the UAV (the learnt belief's blend), never above v_max
    assert learner.predicted_speed_limit_mps(here[None])[0] == pytest.approx(3.0)
    assert np.all(learner.predicted_speed_limit_mps(probe) <= s.uav.max_speed_mps)


def test_camera_turns_towards_the_undecided_rays_and_keeps_the_path_in_view() -> None:
    """A UAV at 45 m flying east in a street, its serving BS 150 m to the north-north-east
    (bearing 73 deg, outside the view along the velocity): the rays from its route cross unknown
    lots (P(LoS) 0.14-0.5), so the camera turns towards them but
    keeps the plan's next 27.5 m (braking reach) 10 deg inside its 120 deg view; once the lots
    are known there is nothing to gain and it looks along the velocity."""
    s = scenario_from_dict({"seed": 1, "area": {"size_x_m": 400.0, "size_y_m": 400.0}})
    a, cc = s.area, s.city
    lay = manhattan_layout(a.size_x_m, a.cell_m, cc.building_width_m, cc.street_width_m)
    street_y = 0.5 * (lay[1][1] + lay[2][0]) * a.cell_m
    h = np.zeros((400, 400))
    city = City(1.0, h, boxes_from_raster(h, 1.0), (BaseStation(0, 130.0, 260.0, 25.0),))
    st = explorer(s, city)
    p = np.array([100.0, street_y, 45.0])
    v = np.array([10.0, 0.0, 0.0])
    route = p + np.outer(np.arange(1, 21) * 0.5, v)
    yaw = st.camera_yaw_rad(p, v, route, 0.0)
    half = math.radians(60.0 - 10.0)
    assert 0.0 < yaw <= half + 1e-9, math.degrees(yaw)
    near = route[np.linalg.norm(route - p, axis=1) <= st.settings.perception.reach_m]
    assert np.all(np.abs(np.arctan2(near[:, 1] - p[1], near[:, 0] - p[0]) - yaw) <= half + 1e-9)
    # a plan heading +40 deg keeps every candidate within 50 deg of it: no turn to -30 deg
    d40 = np.array([math.cos(math.radians(40)), math.sin(math.radians(40)), 0.0])
    cands = np.degrees(st.candidate_headings(p, p + np.outer(np.arange(1, 21) * 5.0, d40), math.radians(40)))
    assert cands[0] == pytest.approx(40.0) and cands.size > 1
    assert np.all((cands >= -10.0 - 1e-6) & (cands <= 90.0 + 1e-6)), cands
    # hovering, no plan, or the inactive ablation: the mission's default heading
    assert st.camera_yaw_rad(p, np.zeros(3), route, 1.0) == 1.0
    assert st.camera_yaw_rad(p, v, None, 1.0) == 1.0
    assert explorer(s, city, "ecaaf-plus-speed").camera_yaw_rad(p, v, route, 0.0) == 0.0
    # everything known (the empty city, proven flat): no undecided cell, no turn
    ix, iy = np.meshgrid(np.arange(400), np.arange(400), indexing="ij")
    st.explored.observe_exact(ix.ravel(), iy.ravel(), np.zeros(ix.size))
    st.observe_map(ix.ravel(), iy.ravel())
    assert st.camera_yaw_rad(p, v, route, 0.0) == 0.0


# -- closed loop -------------------------------------------------------------------------------------
@pytest.mark.parametrize("seed", [1, 2])
def test_active_perception_keeps_every_safety_invariant(seed: int) -> None:
    """Random cities x seeds, the camera turned whenever anything is gained: never inside a
    building, within the altitude band, never faster than the limit in force, and never into a
    cell the map did not prove free when the step began (the stop-before-unobserved rule sees
    what the camera actually observed).

    The mission runs east along a street with its BS 340 m to the north, so that the rays to
    the BS leave the view along the velocity and cross lots beyond the camera's range: in a
    small city with the BS near the route the camera proves every lot on the rays within a few
    frames, P(LoS) is 0 or 1 along the whole route and the camera never turns (nothing would be
    tested)."""
    s = scenario_from_dict(
        {
            "seed": seed,
            "area": {"size_x_m": 400.0, "size_y_m": 400.0},
            "mission": {"time_limit_s": 120.0},
            "planning": {"plus": {"perception_min_gain": 0.0}},
        }
    )
    lay = manhattan_layout(s.area.size_y_m, s.area.cell_m, s.city.building_width_m, s.city.street_width_m)
    y = 0.5 * (lay[0][1] + lay[1][0]) * s.area.cell_m  # the street between the first two rows
    city = dataclasses.replace(build_city(s), stations=(BaseStation(0, 200.0, 397.0, 25.0),))
    start, goal = np.array([30.0, y, 30.0]), np.array([370.0, y, 30.0])
    m = Mission(s, city, start, goal, "ecaaf-plus")
    turned = []
    hook = m.strategy.camera_yaw_rad  # type: ignore[attr-defined]

    def watch(p: np.ndarray, v: np.ndarray, route: object, default: float) -> float:
        yaw = hook(p, v, route, default)
        turned.append(abs((yaw - default + math.pi) % (2 * math.pi) - math.pi) > 1e-9)
        return yaw

    m.strategy.camera_yaw_rad = watch  # type: ignore[attr-defined]
    reason = None
    while reason is None:
        before = m.p.copy()
        reason = m.step()
        cell = np.floor(m.p[:2] / city.cell_m).astype(int)
        if not np.array_equal(cell, np.floor(before[:2] / city.cell_m).astype(int)):
            assert m.explored.upper_m[cell[0], cell[1]] < m.p[2], (m.t_s, m.p)
    assert reason == "arrived", (reason, m.plan.reason if m.plan else "")
    tr = m.trace.freeze()
    p = tr.positions_m
    assert np.all(city.is_free(p))
    assert np.all((p[:, 2] >= s.uav.min_altitude_m - 1e-6) & (p[:, 2] <= s.uav.max_altitude_m + 1e-6))
    speed = np.linalg.norm(tr.velocities_mps, axis=1)[:-1]
    assert np.all(speed <= tr["speed_limit_mps"][:-1] + 1e-9)
    assert any(turned), "the camera never turned: the invariants were not exercised"
    assert np.all(np.isfinite(tr["camera_yaw_rad"]))


def _corridor_city() -> tuple[Scenario, City, np.ndarray, np.ndarray]:
    """The procedural street grid (400 m x 240 m) with every lot a 60 m tower (above the 50 m
    ceiling); one BS at the east end of the street y = 120 m: that street is LoS along its whole
    length, the parallel street one block south (y = 62.5 m), the straight route, is NLoS."""
    s = scenario_from_dict(
        {"seed": 1, "area": {"size_x_m": 400.0, "size_y_m": 240.0}, "mission": {"time_limit_s": 200.0}}
    )
    a, cc = s.area, s.city
    h = np.zeros((400, 240))
    for i0, i1 in manhattan_layout(a.size_x_m, a.cell_m, cc.building_width_m, cc.street_width_m):
        for j0, j1 in manhattan_layout(a.size_y_m, a.cell_m, cc.building_width_m, cc.street_width_m):
            h[i0:i1, j0:j1] = 60.0
    city = City(1.0, h, boxes_from_raster(h, 1.0), (BaseStation(0, 397.0, 120.0, 25.0),))
    return s, city, np.array([8.0, 62.5, 30.0]), np.array([370.0, 62.5, 30.0])


def test_explorer_finds_the_los_corridor_from_an_empty_map() -> None:
    """The street grid's prior says the BS's own street is LoS (its rays cross street cells
    only) and the straight street NLoS; ecaaf-plus flies the corridor from an empty map, the
    paper-faithful ECAAF (unknown space is LoS) flies the straight street."""
    s, city, start, goal = _corridor_city()
    out = {}
    for name in ("ecaaf-plus", "ecaaf"):
        r = Mission(s, city, start, goal, name).run()
        assert r.end_reason == "arrived", (name, r.reason_text)
        in_corridor = (r.trace["y_m"] > 112.0) & (r.trace["y_m"] < 128.0)
        out[name] = (float(in_corridor.mean()), compute_metrics(r, city).nlos_distance_ratio_pct)
    assert out["ecaaf-plus"][0] > 0.4 and out["ecaaf-plus"][1] < 60.0, out
    assert out["ecaaf"][0] == 0.0 and out["ecaaf"][1] > 90.0, out
