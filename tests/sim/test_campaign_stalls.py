"""Campaign missions that ended "unreachable" (stalled) or crashed, replayed whole: each arrives.

Each case is test TEST of ``ecaaf campaign --seed SEED`` for one strategy, with the scenario
overrides named (the campaign's derived scenario, city and endpoints:
:func:`ecaaf.experiments.campaign.campaign_test_case`); ``scripts/replay_campaign_test.py TEST
STRATEGY --seed SEED --set KEY=VALUE`` flies the same. The mechanisms are rebuilt by hand in
``tests/planning/test_false_stalls.py``. One case per mechanism is replayed by default, on the
defaults and on the new defaults (18 missions, 3-20 s each with the suite's interpreted MPC);
``ECAAF_ALL_STALL_CASES=1`` adds the other missions found (14 more, ECAAF's 10-20 s each).

The cases are checked on the defaults of the time of writing and on those the project is moving
to (BS-aimed UAV antenna, fading downlink delivery), where a case's own overrides leave them.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
import pytest

from ecaaf.config import load_scenario
from ecaaf.experiments.campaign import campaign_test_case
from ecaaf.sim.metrics import compute_metrics
from ecaaf.sim.mission import Mission

#: (seed, test, strategy, overrides, what went wrong): one case per mechanism, replayed by default.
CASES: tuple[tuple[int, int, str, dict[str, dict[str, Any]], str], ...] = (
    (7, 47, "globemap", {}, "hovered 20 m above its goal: cones short of the goal (carrot walk)"),
    (3, 6, "baseline", {}, "hovered at the first wall it mapped: the wall's fill below the street"),
    (
        0,
        9,
        "globemap",
        {"radio": {"bs_elements_vertical": 1}, "uav": {"antenna": "aimed"}},
        "waited one stage before a slow band, replan after replan (per-stage speed limits)",
    ),
    (0, 9, "baseline", {"planning": {"nlos_weight": 0.0}}, "braked out of the area: InputError"),
    (1, 19, "ecaaf", {}, "hovered in a street slot after 11 m: a wall corner filled below the others"),
    (0, 1, "baseline", {}, "hovered 1.7 m short of a corridor's end: a pit behind the wall's raised face"),
    (
        0,
        12,
        "ecaaf",
        {},
        "hovered at the ceiling over a roof: its field cells' way out ran through the block",
    ),
    (2, 50, "baseline", {}, "hovered in a corridor one field cell wide: the carrots' walk bounced across it"),
    (
        1,
        8,
        "ecaaf",
        {},
        "hovered 17 m above its destination: the street round it, seen only over a 35 m wall, "
        "was a roof in the cautious raster (crossed above at 29.3-29.7 m)",
    ),
)

#: The other missions found stalling, by the same mechanisms (10-20 s each for ECAAF): replayed
#: with ``ECAAF_ALL_STALL_CASES=1``.
MORE_CASES: tuple[tuple[int, int, str, dict[str, dict[str, Any]], str], ...] = (
    (0, 9, "baseline", {"uav": {"antenna": "nadir"}}, "as seed 3 test 6"),
    (0, 84, "ecaaf-plus", {}, "as seed 2 test 50, after 346 m"),
    (0, 6, "globemap", {"planning": {"nlos_weight": 5.0}}, "as seed 0 test 9 with one element"),
    (0, 8, "ecaaf", {"planning": {"nlos_weight": 5.0}}, "stalled"),
    (0, 13, "ecaaf", {"radio": {"bs_elements_vertical": 4}, "uav": {"antenna": "aimed"}}, "stalled"),
    (
        0,
        18,
        "ecaaf",
        {
            "radio": {"bs_elements_vertical": 1},
            "uav": {"antenna": "aimed"},
            "offload": {"downlink_model": "fading"},
        },
        "stalled",
    ),
    (1, 8, "ecaaf", {"radio": {"bs_elements_vertical": 1}, "uav": {"antenna": "aimed"}}, "stalled"),
)
ALL_CASES = bool(os.environ.get("ECAAF_ALL_STALL_CASES"))

#: The defaults the project is moving to, where a case does not set them itself.
NEW_DEFAULTS: dict[str, dict[str, Any]] = {
    "uav": {"antenna": "aimed"},
    "offload": {"downlink_model": "fading"},
}


def _with_new_defaults(overrides: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    out = {k: dict(v) for k, v in overrides.items()}
    for section, fields in NEW_DEFAULTS.items():
        for key, value in fields.items():
            out.setdefault(section, {}).setdefault(key, value)
    return out


def _fly(seed: int, test: int, strategy: str, overrides: dict[str, dict[str, Any]]) -> None:
    scenario, city, start, goal = campaign_test_case(load_scenario(seed=seed, **overrides), test)
    result = Mission(scenario, city, start, goal, strategy).run()
    m = compute_metrics(result, city)
    where = "" if result.planner_state is None else result.planner_state.describe()
    assert result.end_reason == "arrived", f"{result.end_reason}: {result.reason_text}; {where}"
    assert m.collisions == 0
    assert float(np.linalg.norm(result.trace.positions_m[-1] - goal)) <= scenario.mission.goal_tolerance_m


def _id(case: tuple[int, int, str, dict[str, dict[str, Any]], str]) -> str:
    seed, test, strategy, overrides, _ = case
    keys = "-".join(f"{k}={v}" for fields in overrides.values() for k, v in fields.items())
    return f"seed{seed}-test{test}-{strategy}" + (f"-{keys}" if keys else "")


@pytest.mark.parametrize(("seed", "test", "strategy", "overrides", "why"), CASES, ids=[_id(c) for c in CASES])
def test_campaign_mission_arrives(
    seed: int, test: int, strategy: str, overrides: dict[str, dict[str, Any]], why: str
) -> None:
    _fly(seed, test, strategy, overrides)


@pytest.mark.parametrize(("seed", "test", "strategy", "overrides", "why"), CASES, ids=[_id(c) for c in CASES])
def test_campaign_mission_arrives_on_the_new_defaults(
    seed: int, test: int, strategy: str, overrides: dict[str, dict[str, Any]], why: str
) -> None:
    _fly(seed, test, strategy, _with_new_defaults(overrides))


@pytest.mark.skipif(not ALL_CASES, reason="set ECAAF_ALL_STALL_CASES=1 to replay every stalled mission found")
@pytest.mark.parametrize("new_defaults", [False, True], ids=["defaults", "new-defaults"])
@pytest.mark.parametrize(
    ("seed", "test", "strategy", "overrides", "why"), MORE_CASES, ids=[_id(c) for c in MORE_CASES]
)
def test_more_campaign_missions_arrive(
    seed: int, test: int, strategy: str, overrides: dict[str, dict[str, Any]], why: str, new_defaults: bool
) -> None:
    _fly(seed, test, strategy, _with_new_defaults(overrides) if new_defaults else overrides)


#: Missions that still stall, with the mechanism found (issue 23): each xfails strictly, so the
#: fix that makes it arrive turns it red until it moves to ``CASES``. Replayed with
#: ``ECAAF_ALL_STALL_CASES=1`` (40 s of wall time each).
KNOWN_STALLS: tuple[tuple[int, int, str, dict[str, dict[str, Any]], str], ...] = (
    (
        0,
        1,
        "ecaaf-plus-prior",
        {},
        "hovers after 41 m at the mouth of a corridor one field cell wide that is a floor of T across "
        "both y and z: the MPC's carrots walk 2 m steps, whose Heun mean cancels there (the walk "
        "stops at its start), so the cone gives no pull",
    ),
)


@pytest.mark.skipif(not ALL_CASES, reason="set ECAAF_ALL_STALL_CASES=1 to replay every stalled mission found")
@pytest.mark.parametrize(
    ("seed", "test", "strategy", "overrides", "why"), KNOWN_STALLS, ids=[_id(c) for c in KNOWN_STALLS]
)
@pytest.mark.xfail(strict=True, reason="a known stall (issue 23), see KNOWN_STALLS")
def test_known_stalls_still_stall(
    seed: int, test: int, strategy: str, overrides: dict[str, dict[str, Any]], why: str
) -> None:
    _fly(seed, test, strategy, overrides)
