"""Three strategies on one planner: the LoS corridor scene, the adapters and the registry."""

from __future__ import annotations

import numpy as np
import pytest

from ecaaf.config import MissionConfig
from ecaaf.errors import InputError
from ecaaf.mapping.explored import ExploredMap
from ecaaf.planning.strategies import (
    BaselineStrategy,
    StrategyInputs,
    known_strategies,
    make_strategies,
    make_strategy,
    register_strategy,
)

from ._scenes import FakeRadioMap, fly, small_planner

AREA = (240.0, 200.0)
START = np.array([20.0, 60.0, 30.0])
GOAL = np.array([220.0, 60.0, 30.0])
BAND = (90.0, 130.0)  # the LoS corridor: y in [90, 130], 30 m north of the straight route
BS = np.array([[120.0, 600.0, 25.0], [-300.0, 100.0, 25.0]])  # serving BS far north


def speed_model(
    uplink_bps: np.ndarray, sinr_db: np.ndarray | None, downlink_los: np.ndarray | None = None
) -> np.ndarray:
    """Paper Sec. IV-B: 1 Mbit frames, 2 frames/m, 15 m/s cap; a lost downlink (SINR < 0 dB) halves
    it (the link state, which sets the fading of a delivery, is not used here)."""
    v = np.minimum(15.0, np.asarray(uplink_bps) / 1e6 / 2.0)
    return v if sinr_db is None else np.where(np.asarray(sinr_db) < 0.0, 0.5 * v, v)


def al_hourani_dense(elev_deg: np.ndarray) -> np.ndarray:
    a, b = 12.08, 0.11  # dense urban (Al-Hourani et al. 2014)
    return 1.0 / (1.0 + a * np.exp(-b * (np.asarray(elev_deg) - a)))


def link_capacity(bs: np.ndarray, uav: np.ndarray, los: np.ndarray) -> np.ndarray:
    return np.where(los, 30e6, 6e6)


def _inputs() -> StrategyInputs:
    empty = ExploredMap.empty((240, 200), 1.0, 150.0)
    return StrategyInputs(
        speed_model=speed_model,
        serving_bs=0,
        bs_positions_m=BS,
        explored=empty,
        true_map=ExploredMap.from_truth(np.zeros((240, 200)), 1.0),
        los_probability=al_hourani_dense,
        uplink_capacity_bps=link_capacity,
        explored_radio_map=FakeRadioMap(BAND, 30e6, 6e6),
        true_radio_map=FakeRadioMap(BAND, 30e6, 6e6),
        downlink_sinr_db=lambda g_serving, g_int: g_serving - np.max(g_int, axis=0),
    )


def test_scene_is_as_designed() -> None:
    inputs = _inputs()
    ecaaf = make_strategy("ecaaf", inputs)
    base = make_strategy("baseline", inputs)
    pts = np.array([[100.0, 60.0, 30.0], [100.0, 110.0, 30.0]])
    np.testing.assert_allclose(ecaaf.predicted_speed_limit_mps(pts), [3.0, 15.0])
    np.testing.assert_allclose(ecaaf.predicted_nlos(pts), [1.0, 0.0])
    # Baseline: elevation ~1 degree everywhere, P_LoS ~ 0.03, a nearly uniform slow field.
    v = base.predicted_speed_limit_mps(pts)
    assert np.all((v > 3.0) & (v < 3.5)) and abs(v[1] - v[0]) < 0.1
    assert np.all(base.predicted_nlos(pts) > 0.95)
    # The corridor is faster: 2 x 30 m sideways at 3 m/s + 200 m at 15 m/s << 200 m at 3 m/s.
    assert 2 * 30 / 3.0 + 200 / 15.0 < 0.55 * (200 / 3.0)


@pytest.mark.parametrize(
    ("name", "takes_corridor"), [("ecaaf", True), ("globemap", True), ("baseline", False)]
)
def test_los_corridor_is_taken_when_faster(name: str, takes_corridor: bool) -> None:
    strategy = make_strategy(name, _inputs())
    planner = small_planner(AREA, GOAL)
    path, plans = fly(planner, strategy, START, steps=40)
    assert all(p.safe for p in plans)
    reached_y = path[:, 1].max()
    if takes_corridor:
        assert reached_y > BAND[0], reached_y
        # The field's route is the corridor's. T is the cost-to-go of time + w x NLoS time
        # (w = nlos_weight = 1): the corridor costs (1 + w) 2 x 30 m / 3 m/s + 200 m / 15 m/s
        # = 53.3 s (sideways legs in NLoS), the straight NLoS flight (1 + w) 200 / 3 = 133 s.
        w = planner.planning.nlos_weight
        corridor_s = (1 + w) * 2 * 30.0 / 3.0 + 200.0 / 15.0
        assert plans[0].time_to_go_s == pytest.approx(corridor_s, rel=0.1)
        assert plans[0].time_to_go_s < 0.5 * (1 + w) * 200.0 / 3.0
    else:
        assert reached_y < START[1] + 10.0, reached_y
        assert path[-1, 0] > START[0] + 30.0  # it flew straight on, towards the goal


def test_globemap_sees_interference_and_ecaaf_does_not() -> None:
    inputs = _inputs()
    glob = make_strategy("globemap", inputs)
    ecaaf = make_strategy("ecaaf", inputs)
    # FakeRadioMap gains: BS 1 is 5 dB weaker everywhere, so SINR = +5 dB: no halving.
    p = np.array([[100.0, 110.0, 30.0]])
    assert glob.predicted_speed_limit_mps(p)[0] == pytest.approx(15.0)
    inputs.true_radio_map.query = lambda b, xyz: FakeRadioMap(BAND, 30e6, 6e6).query(1 - b, xyz)  # type: ignore[method-assign]
    glob = make_strategy("globemap", inputs)
    assert glob.predicted_speed_limit_mps(p)[0] == pytest.approx(7.5)  # interferer now stronger
    assert ecaaf.predicted_speed_limit_mps(p)[0] == pytest.approx(15.0)


def test_hooks_reach_the_radio_map() -> None:
    inputs = _inputs()
    ecaaf = make_strategy("ecaaf", inputs)
    ecaaf.observe_map(np.array([1, 2]), np.array([3, 4]))
    ecaaf.observe_csi(np.array([10.0, 10.0, 30.0]), np.array([False]))
    rm = inputs.explored_radio_map
    assert rm.updates == [2] and rm.csi[0][0] == 0
    base = make_strategy("baseline", inputs)
    base.observe_csi(np.array([10.0, 10.0, 30.0]), np.array([False]))  # ignored by design
    assert isinstance(base, BaselineStrategy)
    # Obstacles are the explored map's lower bounds, read live.
    inputs.explored.observe_exact(np.array([5]), np.array([6]), np.array([40.0]))
    assert base.obstacle_heights_m[5, 6] == 40.0 and ecaaf.obstacle_heights_m[5, 6] == 40.0


def test_registry_by_name_and_user_strategy() -> None:
    assert {"baseline", "ecaaf", "globemap"} <= set(known_strategies())
    with pytest.raises(InputError, match=r"unknown strategy 'nope'; known: .*baseline.*ecaaf.*globemap"):
        make_strategy("nope", _inputs())
    with pytest.raises(InputError, match=r"mission\.strategies: unknown strategy 'typo'"):
        make_strategies(MissionConfig(strategies=["ecaaf", "typo"]), lambda n: _inputs())

    @register_strategy("test-fourth")
    def _fourth(inputs: StrategyInputs) -> BaselineStrategy:
        base = make_strategy("baseline", inputs)
        assert isinstance(base, BaselineStrategy)
        base.name = "test-fourth"
        return base

    made = make_strategies(MissionConfig(strategies=["baseline", "test-fourth"]), lambda n: _inputs())
    assert [s.name for s in made.values()] == ["baseline", "test-fourth"]


def test_missing_inputs_are_named() -> None:
    inputs = _inputs()
    inputs.explored_radio_map = None
    with pytest.raises(InputError, match=r"strategy 'ecaaf' needs StrategyInputs\.explored_radio_map"):
        make_strategy("ecaaf", inputs)
    inputs = _inputs()
    inputs.serving_bs = 5
    with pytest.raises(InputError, match="serving_bs 5"):
        make_strategy("baseline", inputs)


def test_cautious_raster_rules_and_window() -> None:
    """Hand-set cells: a wall hit counts to its upper bound, a column crossed above counts to
    ``upper - margin``, a never-observed cell stays free; a window gives the same cells."""
    from ecaaf.planning.strategies import cautious_heights_m

    em = ExploredMap.empty((6, 5), 1.0, 150.0)
    em.lower_m[1, 1], em.upper_m[1, 1] = 25.0, 150.0  # wall hit, top never seen
    em.lower_m[2, 3], em.upper_m[2, 3] = 10.0, 30.0  # wall hit, top bounded
    em.upper_m[4, 0] = 20.0  # crossed above at 20 m
    em.upper_m[5, 4] = 2.0  # crossed above at 2 m: upper - margin < 0, the lower bound 0 holds
    full = cautious_heights_m(em, 3.0)
    want = np.zeros((6, 5))
    want[1, 1], want[2, 3], want[4, 0] = 150.0, 30.0, 17.0
    assert np.array_equal(full, want)
    win = (slice(1, 5), slice(0, 4))
    assert np.array_equal(cautious_heights_m(em, 3.0, win), full[win])


@pytest.mark.parametrize("name", ["baseline", "globemap"])
def test_fixed_beliefs_memoise_the_fields_query(name: str) -> None:
    """Baseline and GlobeMap are fixed functions of position: a repeated large query (the field's
    cell centres) is answered from the memo, equal to a fresh evaluation and read-only; small
    queries and other points are evaluated afresh."""
    inputs = _inputs()
    belief = make_strategy(name, inputs)
    rng = np.random.default_rng(3)
    pts = np.column_stack([rng.uniform(0, 240, 5000), rng.uniform(0, 200, 5000), rng.uniform(10, 50, 5000)])
    fresh = make_strategy(name, inputs)
    calls = []
    for method in ("predicted_speed_limit_mps", "predicted_nlos"):
        first = getattr(belief, method)(pts)
        again = getattr(belief, method)(pts.copy())  # same points, another array
        assert again is first and not first.flags.writeable
        np.testing.assert_array_equal(first, getattr(fresh, method)(pts))
        moved = pts + np.array([0.0, 0.0, 1.0])
        assert getattr(belief, method)(moved) is not first
        np.testing.assert_array_equal(getattr(belief, method)(moved), getattr(fresh, method)(moved))
        small = getattr(belief, method)(pts[:10])
        assert small.flags.writeable
        calls.append(first)
    assert calls[0] is not calls[1]  # speed and NLoS memos are separate
