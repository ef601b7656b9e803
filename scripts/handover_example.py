"""Fly a scenario with the serving BS fixed and with A3 handover, per strategy; print a table.

    PYTHONPATH=src python scripts/handover_example.py examples/scenarios/handover.toml

One row per (strategy, mode): the end reason, handovers (of which ping-pongs), interruption time (s), duration (s),
mean uplink (Mbit/s), time per serving BS (s) and the mission's wall time (s). The scenario's
own [handover] section is overridden by each mode (its other keys kept).
"""

from __future__ import annotations

import sys
import time

from ecaaf import Mission, build_city, load_scenario, mission_endpoints
from ecaaf.errors import EcaafError
from ecaaf.sim.metrics import compute_metrics

STRATEGIES = ("baseline", "ecaaf", "globemap")


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: handover_example.py SCENARIO.toml", file=sys.stderr)
        return 2
    try:
        rows = ["| strategy | mode | end | handovers (ping-pong) | interruption s | duration s | mean uplink Mbit/s | time per BS s | wall s |",
                "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
        for mode in ("fixed", "a3"):
            s = load_scenario(argv[0], handover={"mode": mode})
            city = build_city(s)
            start, goal = mission_endpoints(s, city)
            for name in STRATEGIES:
                t0 = time.perf_counter()
                m = Mission(s, city, start, goal, name)
                r = m.run()
                wall = time.perf_counter() - t0
                met = compute_metrics(r, city)
                per_bs = met.serving_time_s or {str(m.serving): met.duration_s}
                rows.append(
                    f"| {name} | {mode} | {met.end_reason} | {met.handovers or 0} ({met.ping_pongs or 0})"
                    f" | {met.interruption_s or 0.0:.1f}"
                    f" | {met.duration_s:.1f} | {met.mean_uplink_mbps:.2f}"
                    f" | {', '.join(f'BS{b} {t:.1f}' for b, t in sorted(per_bs.items()))} | {wall:.0f} |"
                )
                print(rows[-1], file=sys.stderr, flush=True)
    except EcaafError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print("\n".join(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
