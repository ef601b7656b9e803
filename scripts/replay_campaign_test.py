"""Replay one campaign test's mission for one strategy, e.g. to study a mission that stalled.

    .venv/bin/python scripts/replay_campaign_test.py TEST STRATEGY [--seed S] [-c CONFIG]
        [--set KEY=VALUE ...] [--profile]

Test TEST of ``ecaaf campaign --seed S [-c CONFIG]`` gets the same derived scenario, city,
endpoints and faults here; ``--set planning.nlos_weight=0`` (repeatable) overrides a field of the base scenario by
its dotted path first, as a sweep configuration does (the value is read as TOML, else as a
string). The campaign's workers run numba with max(1, cores // workers) threads (set
NUMBA_NUM_THREADS to match). Prints the end reason, distance, duration, fallbacks and the
real-time factor, the safety figures (faults injected and survived among them), and for a
mission that did not arrive the planner's state at its end;
``--profile`` adds the 40 most expensive calls (cProfile).
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
import time
import tomllib
from typing import Any

from ecaaf.config import load_scenario
from ecaaf.errors import ConfigError
from ecaaf.experiments.campaign import campaign_test_case
from ecaaf.sim.metrics import compute_metrics
from ecaaf.sim.mission import Mission
from ecaaf.sim.safety import compute_safety


def overrides(pairs: list[str]) -> dict[str, Any]:
    """``["a.b=1", "a.c=x"]`` -> ``{"a": {"b": 1, "c": "x"}}`` (values read as TOML, else text)."""
    out: dict[str, Any] = {}
    for pair in pairs:
        key, sep, text = pair.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set {pair!r}: expected KEY=VALUE, e.g. planning.nlos_weight=0")
        try:
            value = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            value = text
        *parents, leaf = key.strip().split(".")
        d = out
        for p in parents:
            d = d.setdefault(p, {})
        d[leaf] = value
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("test", type=int)
    ap.add_argument("strategy")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("-c", "--config", default=None, help="the campaign's scenario TOML")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="sets")
    ap.add_argument("--profile", action="store_true")
    args = ap.parse_args()
    try:
        base = load_scenario(args.config, seed=args.seed, **overrides(args.sets))
    except ConfigError as err:
        sys.exit(f"error: {err}")
    scenario, city, start, goal = campaign_test_case(base, args.test)
    mission = Mission(scenario, city, start, goal, args.strategy)
    t0 = time.perf_counter()
    if args.profile:
        prof = cProfile.Profile()
        result = prof.runcall(mission.run)
        pstats.Stats(prof).sort_stats("cumulative").print_stats(40)
    else:
        result = mission.run()
    wall_s = time.perf_counter() - t0
    m = compute_metrics(result, city)
    print(
        f"test {args.test} {args.strategy}: {result.end_reason} ({result.reason_text}); "
        f"{m.distance_m:.1f} m, {m.duration_s:.1f} s, {m.fallbacks} fallbacks; "
        f"wall {wall_s:.1f} s, real-time factor {m.duration_s / wall_s:.1f}"
    )
    print("safety:", compute_safety(result, city, scenario.uav).to_dict())
    if getattr(result, "planner_state", None) is not None:
        print("planner state at the end:", result.planner_state.describe())


if __name__ == "__main__":
    main()
