"""Handover in closed loop ([handover] mode = "a3"): the interruption step by step, the missions'
invariants on a route built to hand over, strategies that follow the serving BS, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ecaaf.config import Scenario, scenario_from_dict
from ecaaf.errors import ConfigError, InputError
from ecaaf.experiments.endpoints import mission_endpoints
from ecaaf.mapping.explored import ExploredMap
from ecaaf.offload.model import OffloadModel
from ecaaf.planning.strategies import make_strategy
from ecaaf.sim.metrics import compute_metrics
from ecaaf.sim.mission import Mission
from ecaaf.sim.trace import INTERRUPTED_COLUMN, ProcessingMode
from ecaaf.sim.wiring import strategy_inputs
from ecaaf.world import build_city

SPEED_TOL_MPS = 1e-9
INTERRUPTION_S = 0.3  # 3 steps of 0.1 s


def corridor(mode: str = "a3", **handover: float) -> Scenario:
    """Two BSs at the ends of a 240 m street and a flight from one to the other: built to hand over."""
    return scenario_from_dict(
        {
            "seed": 1,
            "area": {"size_x_m": 240.0, "size_y_m": 80.0},
            "stations": {"count": 2, "positions_m": [[11.0, 41.0], [229.0, 39.0]]},
            "mission": {"start_m": [20.0, 40.0], "destination_m": [220.0, 40.0], "time_limit_s": 80.0},
            "handover": {"mode": mode, "interruption_time_s": INTERRUPTION_S, **handover},
        }
    )


@pytest.fixture(scope="module")
def flown() -> tuple[Scenario, object, dict[str, Mission]]:
    s = corridor()
    city = build_city(s)
    start, goal = mission_endpoints(s, city)
    missions = {name: Mission(s, city, start, goal, name) for name in ("baseline", "ecaaf", "globemap")}
    for m in missions.values():
        m.result = m.run()  # type: ignore[attr-defined]
    return s, city, missions


def test_a3_missions_hand_over_and_keep_the_invariants(flown) -> None:
    s, city, missions = flown
    for name, m in missions.items():
        r = m.result
        tr = r.trace
        p = tr.positions_m
        assert r.end_reason == "arrived", name
        assert np.all(city.is_free(p)), f"{name}: inside a building"
        assert np.all(p[:, 2] <= s.uav.max_altitude_m + 1e-6) and np.all(
            p[:, 2] >= s.uav.min_altitude_m - 1e-6
        )
        speed = np.linalg.norm(tr.velocities_mps, axis=1)[:-1]
        assert np.all(speed <= tr["speed_limit_mps"][:-1] + SPEED_TOL_MPS), f"{name}: faster than the limit"
        met = compute_metrics(r, city)
        assert met.handovers is not None and met.handovers >= 1, name
        # the serving BS of the trace, the mission's and the strategy's agree at the end
        assert int(tr["serving_bs"][-1]) == m.serving == m.truth.serving == m.strategy.serving_bs
        assert met.serving_time_s is not None
        assert sum(met.serving_time_s.values()) == pytest.approx(met.duration_s)
        assert met.handovers == m.handover.handovers  # type: ignore[union-attr]


def test_interruption_forces_onboard_for_exactly_its_duration(flown) -> None:
    s, _, missions = flown
    n = round(INTERRUPTION_S / s.mission.dt_s)
    local_rate_hz = s.offload.local_frame_rate_hz
    for name, m in missions.items():
        tr = m.result.trace
        cut = tr[INTERRUPTED_COLUMN]
        starts = np.flatnonzero(np.diff(tr["serving_bs"])) + 1  # the rows where a new BS serves
        assert starts.size >= 1
        for k in starts:
            assert not cut[k - 1], f"{name}: interrupted before the handover at row {k}"
            assert np.all(cut[k : k + n]), f"{name}: not interrupted at a row of {k}..{k + n - 1}"
            assert np.all(tr["mode"][k : k + n] == ProcessingMode.LOCAL)
            assert np.all(tr["update_rate_hz"][k : k + n] == local_rate_hz)
            # right after it the edge is back (it wins everywhere on this street) with its higher rate
            assert not cut[k + n] and tr["mode"][k + n] == ProcessingMode.EDGE, name
            assert tr["update_rate_hz"][k + n] > local_rate_hz
        assert int(np.count_nonzero(cut)) == n * starts.size, name
        met = compute_metrics(m.result)
        assert met.interruption_s == pytest.approx(n * starts.size * s.mission.dt_s)


def test_a3_mission_is_deterministic(flown) -> None:
    s, city, missions = flown
    again = Mission(s, city, missions["globemap"].start_m, missions["globemap"].goal_m, "globemap").run()
    assert again.trace.equals(missions["globemap"].result.trace)


def test_fixed_mode_has_no_handover_column_nor_figures() -> None:
    s = corridor("fixed")
    city = build_city(s)
    start, goal = mission_endpoints(s, city)
    m = Mission(s, city, start, goal, "globemap")
    r = m.run()
    assert INTERRUPTED_COLUMN not in r.trace.names
    assert np.all(r.trace["serving_bs"] == m.serving)
    d = compute_metrics(r, city).to_dict()
    assert not {"handovers", "interruption_s", "serving_time_s"} & set(d)


def _strategy(s: Scenario, city, name: str, serving: int):
    explored = ExploredMap.empty(city.shape, city.cell_m, prior_max_m=s.city.height_max_m)
    offload = OffloadModel(s.vision, s.offload, s.uav, radio=s.radio)
    return make_strategy(name, strategy_inputs(name, s, city, serving, explored, offload))


@pytest.mark.parametrize("name", ["baseline", "ecaaf", "globemap"])
def test_best_bs_is_the_best_of_the_fixed_beliefs(name: str) -> None:
    """Brute force: the a3 belief's speed limit and best BS per point are the max and argmax of the
    beliefs built for each BS as the one fixed serving BS; after a handover its serving-BS belief
    is the fixed belief of the new BS."""
    a3, fixed = corridor(), corridor("fixed")
    city = build_city(a3)
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(0, 240, 400), rng.uniform(0, 80, 400), rng.uniform(10, 50, 400)])
    per_bs = [_strategy(fixed, city, name, b) for b in (0, 1)]
    speeds = np.stack([np.asarray(st.predicted_speed_limit_mps(pts)) for st in per_bs])
    follow = _strategy(a3, city, name, 0)
    if name == "ecaaf":
        follow.observe_stations(np.array([True, True]))
    best = np.asarray(follow.predicted_best_bs(pts))
    assert np.allclose(follow.predicted_speed_limit_mps(pts), speeds.max(axis=0))
    tie = np.isclose(speeds[0], speeds[1])
    assert np.array_equal(best[~tie], np.argmax(speeds, axis=0)[~tie])
    assert set(np.unique(best)) == {0, 1}  # the street has a part for each
    follow.switch_serving_bs(1)
    if name == "baseline":
        assert np.allclose(follow.serving_nlos(pts), per_bs[1].predicted_nlos(pts))
    elif name == "globemap":
        assert np.allclose(follow.downlink_sinr_at(pts), per_bs[1].downlink_sinr_at(pts))
    else:
        q = follow.radio_map.query(follow.serving_bs, pts)
        assert np.allclose(q.capacity_bps, per_bs[1].radio_map.query(1, pts).capacity_bps)


def test_ecaaf_plans_only_on_the_bss_it_heard() -> None:
    s = corridor()
    city = build_city(s)
    st = _strategy(s, city, "ecaaf", 0)
    pts = np.array([[200.0, 40.0, 30.0], [30.0, 40.0, 30.0]])
    assert np.all(st.predicted_best_bs(pts) == 0)  # BS 1 not heard yet
    st.observe_stations(np.array([True, True]))
    assert set(
        st.predicted_best_bs(
            np.column_stack([np.linspace(20, 220, 50), np.full(50, 40.0), np.full(50, 30.0)])
        )
    ) == {0, 1}


def test_interruption_rounds_up_to_whole_steps() -> None:
    from ecaaf.sim.handover import HandoverControl

    for t_s, steps in ((0.0, 0), (0.05, 1), (0.1, 1), (0.2, 2), (0.3, 3), (0.31, 4)):
        s = corridor(interruption_time_s=t_s)
        ho = HandoverControl(s, np.array([[11.0, 41.0, 25.0], [229.0, 39.0, 25.0]]), 0, "x")
        assert ho.interruption_steps == steps == math.ceil(round(t_s / s.mission.dt_s, 9))


@pytest.mark.parametrize(
    ("key", "value", "needle"),
    [
        ("time_to_trigger_s", 0.3, "TimeToTrigger"),
        ("filter_coefficient", 10, "FilterCoefficient"),
        ("a3_offset_db", 3.2, "0.5 dB"),
        ("a3_offset_db", 16.0, "[-15, 15]"),
        ("interruption_time_s", -0.1, "[0, 5]"),
        ("mode", "a5", "'fixed', 'a3'"),
    ],
)
def test_bad_handover_settings_are_one_line(key: str, value: object, needle: str) -> None:
    with pytest.raises(ConfigError) as err:
        scenario_from_dict({"handover": {key: value}})
    msg = str(err.value)
    assert msg.startswith(f"handover.{key}") and needle in msg and "\n" not in msg


def test_ecaaf_plus_refuses_handover() -> None:
    s = corridor()
    city = build_city(s)
    with pytest.raises(InputError, match="handover"):
        _strategy(s, city, "ecaaf-plus", 0)


def test_the_shipped_example_scenario_flies_a3_over_three_bss() -> None:
    from pathlib import Path

    from ecaaf.config import load_scenario

    s = load_scenario(Path(__file__).resolve().parents[2] / "examples" / "scenarios" / "handover.toml")
    assert s.handover.mode == "a3" and s.stations.count == 3
    city = build_city(s)
    start, goal = mission_endpoints(s, city)
    assert float(np.linalg.norm(goal - start)) == pytest.approx(540.0)
