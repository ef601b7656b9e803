"""Fault injection: the plan (Poisson windows, per-replanning draws, determinism), the hooks off,
and each fault kind injected in a short mission with the flight's invariants checked."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from ecaaf.config import FAULT_KINDS, Scenario, scenario_from_dict
from ecaaf.errors import ConfigError
from ecaaf.experiments.endpoints import mission_endpoints
from ecaaf.sim.faults import FAULT_BITS, FAULT_COLUMN, FaultInjector, FaultPlan, FaultWindows
from ecaaf.sim.mission import Mission
from ecaaf.sim.safety import SPEED_TOL_MPS, compute_safety
from ecaaf.sim.trace import END_REASONS, ProcessingMode, SolverStatus
from ecaaf.world import build_city


def _scenario(seed: int = 3, time_limit_s: float = 15.0, **faults: float) -> Scenario:
    return scenario_from_dict(
        {
            "seed": seed,
            "area": {"size_x_m": 200.0, "size_y_m": 200.0},
            "mission": {"start_dest_distance_m": 110.0, "time_limit_s": time_limit_s},
            "faults": faults,
        }
    )


# -- the plan --------------------------------------------------------------------------------------
def test_windows_cover_the_poisson_share_of_time() -> None:
    """Onsets of a Poisson process (rate l) each holding d: a time is covered with probability
    1 - exp(-l d); the count of onsets over T has mean l T. Monte Carlo over one long horizon."""
    rng = np.random.default_rng(0)
    per_min, d, horizon = 3.0, 7.0, 200_000.0
    w = FaultWindows.draw(rng, per_min, d, horizon)
    assert np.all(w.start_s[1:] > w.end_s[:-1]) and np.all(w.end_s > w.start_s)  # disjoint, sorted
    covered = float(np.sum(np.minimum(w.end_s, horizon) - w.start_s)) / horizon
    lam = per_min / 60.0
    assert covered == pytest.approx(1.0 - math.exp(-lam * d), abs=0.01)
    # merged windows are the runs between gaps longer than d: their count has mean l T exp(-l d)
    assert len(w) == pytest.approx(lam * horizon * math.exp(-lam * d), rel=0.05)
    t = np.linspace(0.0, horizon, 5001)
    inside = np.array([w.index_at(x) >= 0 for x in t])
    brute = np.array([np.any((w.start_s <= x) & (x < w.end_s)) for x in t])
    assert np.array_equal(inside, brute)


def test_same_seed_same_faults_and_streams_are_independent() -> None:
    on = {
        "edge_outage_per_min": 4.0,
        "uplink_drop_per_min": 4.0,
        "solver_failure_rate": 0.2,
        "csi_error_rate": 0.2,
    }
    a, b = FaultPlan.draw(_scenario(**on)), FaultPlan.draw(_scenario(**on))
    other = FaultPlan.draw(_scenario(seed=4, **on))
    for kind in ("edge_outage", "uplink_drop"):
        assert np.array_equal(a.windows[kind].start_s, b.windows[kind].start_s) and len(a.windows[kind])
    for kind in ("solver_failure", "csi_error"):
        assert np.array_equal(a.per_replan[kind], b.per_replan[kind]) and a.per_replan[kind].any()
    assert not np.array_equal(a.per_replan["solver_failure"], other.per_replan["solver_failure"])
    # one kind's rate does not move another kind's draws
    more = FaultPlan.draw(_scenario(**{**on, "edge_outage_per_min": 9.0}))
    assert np.array_equal(more.windows["uplink_drop"].start_s, a.windows["uplink_drop"].start_s)
    assert np.array_equal(more.per_replan["csi_error"], a.per_replan["csi_error"])
    # about the rate: a fixed fraction of 1801 replannings
    assert a.per_replan["solver_failure"].mean() == pytest.approx(0.2, abs=0.05)


def test_faults_off_hands_everything_back() -> None:
    s = _scenario(edge_outage_duration_s=99.0, pose_spike_sigma_m=9.0)  # durations alone enable nothing
    assert not s.faults.enabled
    inj = FaultInjector(s)
    inj.begin_step(1.0)
    sentinel: Any = object()
    assert inj.truth_link(sentinel) is sentinel and inj.offload_decision(sentinel) is sentinel
    assert inj.edge_answers() and inj.downlink_delivers() and inj.pose_noise_m("local") is None
    r = inj.replanning()
    assert not (r.solver_failure or r.csi_error)
    assert inj.flags() is None and inj.log() is None


def test_bad_fault_settings_are_one_line_errors() -> None:
    with pytest.raises(ConfigError, match=r"faults.solver_failure_rate: .*allowed: \[0, 1\]"):
        _scenario(solver_failure_rate=1.5)
    with pytest.raises(ConfigError, match=r"faults\.edge_timeout_s"):
        _scenario(edge_timeout_s=0.0)
    with pytest.raises(ConfigError, match=r"faults\.csi_error_rat"):
        scenario_from_dict({"faults": {"csi_error_rat": 0.1}})


def test_faults_off_flies_the_same_trace() -> None:
    """Durations, timeouts and factors without a rate change nothing: no ``faults`` column, the
    same trace bit for bit as the scenario without a ``[faults]`` section."""
    plain = _scenario(time_limit_s=4.0)
    idle = _scenario(time_limit_s=4.0, edge_timeout_s=0.1, uplink_drop_factor=0.0, pose_spike_sigma_m=20.0)
    city = build_city(plain)
    start, goal = mission_endpoints(plain, city)
    a = Mission(plain, city, start, goal, "baseline").run()
    b = Mission(idle, city, start, goal, "baseline").run()
    assert FAULT_COLUMN not in a.trace.names and a.faults is None
    assert a.trace.equals(b.trace) and b.faults is None


# -- each fault in a short mission ---------------------------------------------------------------
CASES: dict[str, tuple[str, dict[str, float]]] = {
    "edge_outage": ("globemap", {"edge_outage_per_min": 20.0, "edge_outage_duration_s": 3.0}),
    "downlink_burst": ("baseline", {"downlink_burst_per_min": 30.0, "downlink_burst_duration_s": 1.5}),
    "uplink_drop": ("globemap", {"uplink_drop_per_min": 30.0, "uplink_drop_duration_s": 1.5}),
    "solver_failure": ("globemap", {"solver_failure_rate": 0.5}),
    "pose_spike": ("baseline", {"pose_spike_per_min": 20.0, "pose_spike_duration_s": 2.0}),
    "csi_error": ("ecaaf", {"csi_error_rate": 1.0}),
}


@pytest.fixture(scope="module")
def flown() -> dict[str, tuple[Scenario, Any, Mission, Any, list[Any]]]:
    out = {}
    for kind, (strategy, faults) in CASES.items():
        s = _scenario(**faults)
        city = build_city(s)
        start, goal = mission_endpoints(s, city)
        m = Mission(s, city, start, goal, strategy)
        calls: list[Any] = []  # the pose noise each SLAM call was given
        for proc in (m.edge, m.onboard):
            original = proc.process

            def spy(frame: Any, *args: Any, _orig: Any = original, _calls: list[Any] = calls) -> Any:
                _calls.append(args[0] if args else None)
                return _orig(frame, *args)

            proc.process = spy  # type: ignore[method-assign]
        out[kind] = (s, city, m, m.run(), calls)
    return out


@pytest.mark.parametrize("kind", list(CASES))
def test_fault_is_survived_with_the_invariants_and_counted(flown, kind: str) -> None:
    s, city, _, result, _ = flown[kind]
    tr = result.trace
    p = tr.positions_m
    assert result.end_reason in END_REASONS and result.end_reason != "collision" and result.reason_text
    assert np.all(city.is_free(p)), "inside a building"
    assert np.all(p[:, 2] >= s.uav.min_altitude_m - 1e-6) and np.all(p[:, 2] <= s.uav.max_altitude_m + 1e-6)
    speed = np.linalg.norm(tr.velocities_mps, axis=1)[:-1]
    assert np.all(speed <= tr["speed_limit_mps"][:-1] + SPEED_TOL_MPS)
    # counted: in the result, in the trace's flags, in the safety figures; no other kind
    flags = tr[FAULT_COLUMN]
    assert result.faults.count(kind) >= 1 and result.faults.total == result.faults.count(kind)
    assert np.any(flags & FAULT_BITS[kind]) and not np.any(flags & ~np.int16(FAULT_BITS[kind]))
    safety = compute_safety(result, city, s.uav)
    assert set(safety.faults) == {kind} and safety.violations == 0
    tally = safety.faults[kind]
    assert tally.injected == result.faults.count(kind) == tally.survived
    assert tally.steps == int(np.count_nonzero(flags[:-1] & FAULT_BITS[kind]))


def test_edge_outage_timeout_switches_to_onboard(flown) -> None:
    s, city, m, result, _ = flown["edge_outage"]
    tr = result.trace
    local = tr["mode"] == ProcessingMode.LOCAL
    in_outage = (tr[FAULT_COLUMN] & FAULT_BITS["edge_outage"]) > 0
    clean = Mission(_scenario(), city, m.start_m, m.goal_m, "globemap").run().trace
    assert not np.any(clean["mode"][: len(tr)] == ProcessingMode.LOCAL)  # the edge wins here, without faults
    assert result.faults.edge_timeouts >= 1 and local.any() and np.all(in_outage[local])
    # onboard from the first unanswered frame + the timeout (frames every 0.5 s) to the window's end
    period = 1.0 / s.mission.mapping_frame_rate_hz
    windows = m.faults.plan.windows["edge_outage"]
    t = tr["t_s"]
    for start_s, end_s in zip(windows.start_s, windows.end_s, strict=True):
        rows = (t >= start_s + period + s.faults.edge_timeout_s + s.mission.dt_s) & (t < end_s)
        assert np.all(local[rows]) and np.all(in_outage[rows])
        assert not np.any(local[(t >= end_s + s.mission.dt_s) & (t < end_s + 1.0)])  # back on the edge
    assert result.faults.messages_lost >= 1  # the frames the down edge never answered


def test_uplink_drop_cuts_the_true_uplink(flown) -> None:
    s, _, m, result, _ = flown["uplink_drop"]
    tr = result.trace
    hit = np.flatnonzero(tr[FAULT_COLUMN] & FAULT_BITS["uplink_drop"])
    for k in hit:
        true_bps = m.truth.link(tr.positions_m[k]).uplink_bps
        assert tr["uplink_bps"][k] == pytest.approx(s.faults.uplink_drop_factor * true_bps, rel=1e-12)
    k = np.flatnonzero((tr[FAULT_COLUMN] & FAULT_BITS["uplink_drop"]) == 0)[0]
    assert tr["uplink_bps"][k] == m.truth.link(tr.positions_m[k]).uplink_bps


def test_solver_failures_fall_back(flown) -> None:
    _, _, m, result, _ = flown["solver_failure"]
    tr = result.trace
    hit = (tr[FAULT_COLUMN] & FAULT_BITS["solver_failure"]) > 0
    assert np.all(
        np.isin(tr["solver_status"][hit], [SolverStatus.FALLBACK_SHIFTED, SolverStatus.FALLBACK_BRAKE])
    )
    assert m.planner.fallbacks["solver_fault"] == int(hit.sum()) == result.faults.count("solver_failure")


def test_pose_spikes_reach_the_slam(flown) -> None:
    s, _, _, result, calls = flown["pose_spike"]
    assert s.faults.pose_spike_sigma_m in calls  # frames processed during a spike got its noise
    assert calls.count(None) > 0  # the others the configured one
    assert result.faults.count("pose_spike") >= 1


def test_wrong_csi_verdicts_reach_the_strategy(flown) -> None:
    _, _, m, result, _ = flown["csi_error"]
    tally = m.csi_tally  # every verdict inverted: the realised error rate is 1 - CSI's own (~0)
    wrong = tally.missed_los + tally.false_los
    reports = tally.los_reports + tally.nlos_reports
    assert reports == result.faults.count("csi_error") and wrong >= 0.9 * reports


def test_same_seed_same_faulted_mission(flown) -> None:
    s, city, m, result, _ = flown["solver_failure"]
    again = Mission(s, city, m.start_m, m.goal_m, "globemap").run()
    assert again.trace.equals(result.trace) and again.faults == result.faults


def test_all_faults_at_once_keep_every_kind_apart() -> None:
    rates = {
        k: 20.0
        for k in (
            "edge_outage_per_min",
            "downlink_burst_per_min",
            "uplink_drop_per_min",
            "pose_spike_per_min",
        )
    }
    s = _scenario(time_limit_s=10.0, solver_failure_rate=0.3, csi_error_rate=0.3, **rates)
    city = build_city(s)
    start, goal = mission_endpoints(s, city)
    result = Mission(s, city, start, goal, "baseline").run()
    safety = compute_safety(result, city, s.uav)
    assert set(safety.faults) == set(FAULT_KINDS) and safety.violations == 0
    assert all(t.injected >= 1 and t.survived == t.injected for t in safety.faults.values())


@pytest.mark.parametrize("kind", list(CASES))
def test_fault_counts_match_the_plan(flown, kind: str) -> None:
    """The onsets counted are exactly the plan's: each window that holds a step's time (its
    start, once), each replanning whose draw hit (its time), recomputed from the trace."""
    _, _, m, result, _ = flown[kind]
    tr = result.trace
    t = tr["t_s"]
    plan = m.faults.plan
    if kind in plan.windows:
        w = plan.windows[kind]
        want = [float(a) for a, b in zip(w.start_s, w.end_s, strict=True) if np.any((t >= a) & (t < b))]
    else:
        replans = t[tr["solver_status"] != SolverStatus.NOT_REPLANNED]
        want = [float(x) for x in replans[plan.per_replan[kind][: replans.size]]]
    assert list(result.faults.onsets_s[kind]) == want and len(want) >= 1
