"""``scripts/campaign_subset_table.py --consecutive``: each strategy's paired difference to the
one before it, per test, over the tests where both arrived (an ablation's contributions)."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

from ecaaf.sim.metrics import MissionMetrics

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "campaign_subset_table.py"


def _script():  # type: ignore[no-untyped-def]
    spec = importlib.util.spec_from_file_location("campaign_subset_table", SCRIPT)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _m(strategy: str, duration_s: float, uplink: float, nlos: float, arrived: bool = True) -> MissionMetrics:
    return MissionMetrics(
        strategy,
        "arrived" if arrived else "stalled",
        arrived,
        100.0,
        duration_s,
        uplink,
        nlos,
        0.0,
        0.0,
        0,
        0,
        0.0,
    )


def test_consecutive_differences_by_hand() -> None:
    records = [
        {"a": _m("a", 50.0, 10.0, 40.0), "b": _m("b", 51.0, 10.5, 30.0), "c": _m("c", 40.0, 11.0, 20.0)},
        {
            "a": _m("a", 60.0, 12.0, 50.0),
            "b": _m("b", 62.0, 12.5, 40.0),
            "c": _m("c", 1e3, 0.0, 0.0, arrived=False),
        },
        {"a": _m("a", 70.0, 14.0, 60.0), "b": _m("b", 73.0, 14.5, 50.0), "c": _m("c", 60.0, 15.0, 40.0)},
    ]
    table = _script().consecutive_table(records, ["a", "b", "c"])
    rows = table.splitlines()
    assert rows[0] == "| step | tests | duration s | uplink Mbit/s | NLoS pp |"
    # b - a: durations +1, +2, +3 s: mean 2, half width t(0.975, 2) * 1 / sqrt(3) = 2.484
    half = 4.302652729911275 / math.sqrt(3.0)
    assert (
        rows[2]
        == f"| b vs a | 3 | +2.0 [{2 - half:+.1f}, {2 + half:+.1f}] | +0.50 [+0.50, +0.50] | -10.0 [-10.0, -10.0] |"
    )
    # c - b over the two tests where both arrived: -11, -13 s
    assert rows[3].startswith("| c vs b | 2 | -12.0 [")
