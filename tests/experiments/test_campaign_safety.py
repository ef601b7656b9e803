"""Safety figures and faults in the campaign: every record carries them, the summary gathers them
(checked by hand), ``ecaaf campaign`` prints them under Table 1; the reliability scenario."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest

from ecaaf.config import FAULT_KINDS, Scenario, load_scenario
from ecaaf.config.faults import PER_REPLAN_FAULTS, WINDOWED_FAULTS
from ecaaf.errors import InputError
from ecaaf.experiments.campaign import record_path, run_campaign, run_one_test
from ecaaf.experiments.report import build_safety_summary, format_safety

ROOT = Path(__file__).resolve().parents[2]
RELIABILITY = ROOT / "examples" / "scenarios" / "reliability.toml"


def _small_faulted() -> Scenario:
    """Two short tests in a 200 m city with every fault on at stress rates."""
    return Scenario.model_validate(
        {
            "seed": 2,
            "area": {"size_x_m": 200.0, "size_y_m": 200.0},
            "mission": {"time_limit_s": 10.0, "strategies": ["baseline", "globemap"]},
            "campaign": {"tests": 2, "distance_min_m": 80.0, "distance_max_m": 120.0},
            "faults": {
                "edge_outage_per_min": 12.0,
                "downlink_burst_per_min": 12.0,
                "uplink_drop_per_min": 12.0,
                "pose_spike_per_min": 12.0,
                "solver_failure_rate": 0.2,
                "csi_error_rate": 0.2,
            },
        }
    )


def test_a_faulted_campaign_records_and_prints_safety_and_faults(tmp_path: Path) -> None:
    out = tmp_path / "c"
    outcome = run_campaign(_small_faulted(), out, workers=1, progress=False)
    recs = [json.loads(record_path(out, i).read_text()) for i in range(2)]
    for rec in recs:
        assert set(rec["safety"]) == {"baseline", "globemap"}
        for s, f in rec["safety"].items():
            assert f["collisions"] == f["altitude_violations"] == f["overspeed_steps"] == 0, s
            assert f["max_speed_excess_mps"] <= 1e-6 and f["min_clearance_m"] > 0
            assert sum(t["injected"] for t in f["faults"].values()) > 0
            assert all(t["survived"] == t["injected"] for t in f["faults"].values())
    safety = outcome.summary["safety"]
    assert json.loads((out / "summary.json").read_text())["safety"] == safety
    assert safety["faults_enabled"] and safety["missions_per_strategy"] == 2
    for s in ("baseline", "globemap"):
        injected = sum(
            r["safety"][s]["faults"].get(k, {}).get("injected", 0) for r in recs for k in FAULT_KINDS
        )
        assert sum(t["injected"] for t in safety["strategies"][s]["faults"].values()) == injected
    text = outcome.table_text
    assert text.startswith((out / "table1.txt").read_text().rstrip("\n"))  # Table 1 first, unchanged
    assert "Safety over 2 missions per strategy" in text and "Faults injected / survived" in text
    line = text.splitlines()[len((out / "table1.txt").read_text().splitlines())]  # right under Table 1
    assert line.startswith("Safety: 4 missions, 0 collisions, 0 rows outside [10, 50] m")
    assert "0 steps above the speed limit in force" in line
    total = sum(t["injected"] for f in safety["strategies"].values() for t in f["faults"].values())
    assert f"faults injected {total}, survived {total}" in line and total > 0
    assert (out / "safety.txt").read_text().rstrip("\n") in text
    rows = (out / "safety.csv").read_text().splitlines()
    assert len(rows) == 1 + 2 * 2 and rows[0].startswith("test,seed,strategy,end_reason,min_clearance_m")


def _figures(collisions: int, clear: float | None, faults: dict[str, dict[str, int]]) -> dict[str, object]:
    return {
        "min_clearance_m": clear,
        "min_altitude_m": 10.0 + collisions,
        "max_altitude_m": 40.0 - collisions,
        "altitude_violations": collisions,
        "max_speed_excess_mps": -0.5 * (collisions + 1),
        "overspeed_steps": 0,
        "collisions": collisions,
        "steps": 100,
        "steps_shifted": 3,
        "steps_brake": collisions,
        "steps_onboard": 10,
        "faults": faults,
        "messages_lost": 2,
        "edge_timeouts": 1,
    }


def test_safety_summary_by_hand() -> None:
    tally = {"csi_error": {"injected": 2, "survived": 1, "steps": 2}}
    recs = [
        {"metrics": {"b": {"end_reason": "arrived"}}, "safety": {"b": _figures(0, 4.0, tally)}},
        {"metrics": {"b": {"end_reason": "time_limit"}}, "safety": {"b": _figures(2, None, {})}},
        {"metrics": {"b": {"end_reason": "arrived"}}, "safety": {"b": _figures(1, 2.5, tally)}},
    ]
    s = build_safety_summary(recs, ["b"], Scenario())
    b = s["strategies"]["b"]
    assert b["end_reasons"] == {
        "arrived": 2,
        "time_limit": 1,
        "unreachable": 0,
        "stalled": 0,
        "collision": 0,
        "left_area": 0,
    }
    assert (b["min_clearance_m"], b["min_altitude_m"], b["max_altitude_m"]) == (2.5, 10.0, 40.0)
    assert (b["collisions"], b["altitude_violations"], b["missions_with_violations"]) == (3, 3, 2)
    assert b["max_speed_excess_mps"] == -0.5 and b["steps"] == 300 and b["steps_brake"] == 3
    assert b["faults"] == {
        "csi_error": {"injected": 4, "survived": 2, "steps": 4, "missions": 2, "missions_arrived": 2}
    }
    assert (b["messages_lost"], b["edge_timeouts"]) == (6, 3)
    text = format_safety(s)
    assert "altitude bounds [10, 50] m" in text and "arrived 2, time_limit 1" in text
    assert text.splitlines()[0] == (  # the safety line, by hand from the three records
        "Safety: 3 missions, 3 collisions, 3 rows outside [10, 50] m (altitude 10.00-40.00 m), "
        "0 steps above the speed limit in force (max |v| - limit -0.5 m/s), min clearance 2.50 m; "
        "fallback steps: shifted 9, brake 3, onboard 30 of 300; ends: arrived 2, time_limit 1"
    )
    assert "Faults injected" not in text  # the scenario has no fault enabled
    on = load_scenario(RELIABILITY)
    lines = format_safety(build_safety_summary(recs, ["b"], on)).splitlines()
    assert "; faults injected 4, survived 2; ends: arrived 2, time_limit 1" in lines[0]
    row = next(ln for ln in lines if ln.startswith("csi_error"))
    assert row.split(maxsplit=1)[1].strip() == "4 / 2 (2, 2)"
    assert next(ln for ln in lines if ln.startswith("edge_outage")).split()[-1] == "0"


def test_a_runner_without_safety_figures_is_refused(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="has no safety figures"):
        run_one_test(Scenario(seed=5).model_dump_json(), 0, "bare_runner:run_bare_test")


def test_the_reliability_scenario_is_the_default_with_every_fault_on_for_1000_missions() -> None:
    s = load_scenario(RELIABILITY)
    assert s.campaign.tests * len(s.mission.strategies) >= 1000
    for rate, _ in WINDOWED_FAULTS.values():
        assert getattr(s.faults, rate) > 0, rate
    for prob in PER_REPLAN_FAULTS.values():
        assert getattr(s.faults, prob) > 0, prob
    # only the campaign's size and the faults differ from the default scenario
    raw = tomllib.loads(RELIABILITY.read_text())
    assert set(raw) == {"campaign", "faults"} and set(raw["campaign"]) == {"tests"}
    assert s.model_dump(exclude={"faults", "campaign"}) == Scenario().model_dump(
        exclude={"faults", "campaign"}
    )
    doc = (ROOT / "docs" / "reliability.md").read_text()
    command = f"ecaaf campaign -c examples/scenarios/reliability.toml --tests {s.campaign.tests} --seed 0"
    assert command in doc and command in RELIABILITY.read_text()


def test_records_of_an_older_format_are_refused_in_one_line(tmp_path: Path) -> None:
    """A directory of format-2 records (no safety figures) is not reused nor mixed: one line that
    says so and what to do."""
    out = tmp_path / "c"
    s = Scenario.model_validate({"seed": 7, "campaign": {"tests": 1}})
    run_campaign(s, out, runner="straight_runner:run_straight_test", progress=False)
    manifest = json.loads((out / "manifest.json").read_text())
    (out / "manifest.json").write_text(json.dumps({**manifest, "format": 2}))
    with pytest.raises(InputError, match=r"holds campaign records of format 2 \(this ecaaf writes format 3"):
        run_campaign(s, out, runner="straight_runner:run_straight_test", progress=False)
