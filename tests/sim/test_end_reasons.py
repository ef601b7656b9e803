"""How a mission that does not arrive ends: ``stalled`` and ``left_area`` with the planner's state
in the result and the metrics record, counted by the campaign's summary; never a traceback."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ecaaf.config import Scenario, scenario_from_dict
from ecaaf.experiments.endpoints import mission_endpoints
from ecaaf.experiments.report import build_summary, format_table1
from ecaaf.sim.metrics import MissionMetrics, compute_metrics
from ecaaf.sim.mission import Mission
from ecaaf.sim.trace import END_REASONS, MissionResult
from ecaaf.world import build_city


def _scenario(**safety: float) -> Scenario:
    return scenario_from_dict(
        {
            "seed": 1,
            "area": {"size_x_m": 200.0, "size_y_m": 200.0},
            "mission": {"start_dest_distance_m": 110.0, "time_limit_s": 30.0},
            "planning": {"safety": safety},
        }
    )


def test_a_stall_ends_stalled_with_the_planner_state() -> None:
    """A 0.5 s stall window and one ground square for the whole area: from rest the UAV cannot
    gain 1 s of time-to-go in 0.5 s, so the stall rule fires while the field reaches the
    destination: ``stalled``, not ``unreachable``."""
    s = _scenario(stall_window_s=0.5, stall_ground_cell_m=10_000.0)
    city = build_city(s)
    start, goal = mission_endpoints(s, city)
    result = Mission(s, city, start, goal, "baseline").run()
    assert result.end_reason == "stalled" and "no progress" in result.reason_text
    state = result.planner_state
    assert state is not None and state.field_reaches_position
    last = result.trace.positions_m[-1]
    np.testing.assert_allclose(state.position_m, last)
    assert state.goal_distance_m == pytest.approx(float(np.linalg.norm(goal - last)))
    assert state.t_s == pytest.approx(float(result.trace["t_s"][-1]))
    assert state.best_time_to_go_s is not None and state.time_to_go_s > state.best_time_to_go_s - 1.0
    assert state.speed_limit_mps == pytest.approx(float(result.trace["speed_limit_mps"][-1]))
    assert state.fallbacks.get("stalled") == 1 and state.plan_source == "brake"
    assert state.plan_reason.startswith("stalled") and "field T" in state.describe()
    # The record keeps the state (JSON), and reads back.
    m = compute_metrics(result, city)
    record = json.loads(json.dumps(m.to_dict()))
    assert record["end_reason"] == "stalled" and record["planner_state"]["goal_distance_m"] == pytest.approx(
        state.goal_distance_m
    )
    assert MissionMetrics.from_dict(record) == m


def test_arrived_records_have_no_planner_state() -> None:
    """Records of arrived missions are unchanged: no ``planner_state`` key."""
    m = MissionMetrics("baseline", "arrived", True, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0, 0, 1.0)
    assert "planner_state" not in m.to_dict()
    assert MissionMetrics.from_dict(m.to_dict()) == m


def test_leaving_the_area_ends_the_mission_not_the_program(monkeypatch: pytest.MonkeyPatch) -> None:
    """A UAV pushed out of the area (a planner defect) ends ``left_area`` with the planner's
    state; the truth, which has no link outside the map, is not asked for one."""
    s = _scenario()
    city = build_city(s)
    start, goal = mission_endpoints(s, city)
    mission = Mission(s, city, start, goal, "globemap")
    fly = Mission._fly

    def drift_out(self: Mission, speed_limit_mps: float, dt: float) -> None:
        fly(self, speed_limit_mps, dt)
        if self.t_s >= 1.0:
            self.p = np.array([-0.5, self.p[1], self.p[2]])

    monkeypatch.setattr(Mission, "_fly", drift_out)
    result = mission.run()
    assert result.end_reason == "left_area" and "left the 200 x 200 m area" in result.reason_text
    assert result.planner_state is not None
    assert compute_metrics(result, city).end_reason == "left_area"


def test_summary_counts_defect_endings() -> None:
    def rec(reason: str) -> MissionMetrics:
        return MissionMetrics(
            "baseline", reason, reason == "arrived", 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0, 0, 1.0
        )

    records = [{"baseline": rec(r)} for r in ("arrived", "stalled", "stalled", "left_area", "unreachable")]
    summary = build_summary(records, ["baseline"])
    row = summary["table1"]["baseline"]
    assert (row["arrived"], row["stalled"], row["left_area"]) == (1, 2, 1)
    text = format_table1(summary)
    assert "2 of 5 missions stalled" in text and "1 of 5 missions left the area" in text
    clean = format_table1(build_summary([{"baseline": rec("arrived")}] * 2, ["baseline"]))
    assert "WARNING" not in clean


def test_every_end_reason_is_accepted() -> None:
    from ecaaf.sim.trace import TraceRecorder

    assert {"stalled", "left_area", "unreachable"} <= set(END_REASONS)
    tr = TraceRecorder().freeze()
    for reason in END_REASONS:
        assert MissionResult("b", tr, reason).end_reason == reason  # type: ignore[arg-type]
