"""Table 1 and the paired differences of a subset of a finished campaign: its first N tests and
some of its strategies (the 20-test table of a 100-test campaign; the paper's three strategies of
a four-strategy one), from the records as written, checksums verified.

    .venv/bin/python scripts/campaign_subset_table.py OUT_DIR [--tests N] [--strategies a,b,c]
        [--consecutive]

``--consecutive`` adds each strategy's paired difference to the one before it in the list (an
ablation's contribution of each part: per test, over the tests where both arrived, Student-t
95 % intervals) as a Markdown table.

A test's missions do not depend on the campaign's test count or on the other strategies flown
(each draws from its own streams of the test's seed), so the subset is the campaign that asked
for it would have been.
"""

from __future__ import annotations

import argparse
import itertools
import json
from pathlib import Path

from ecaaf.experiments.campaign_store import record_checksum, record_path
from ecaaf.experiments.report import Estimate, build_summary, format_table1, paired_difference
from ecaaf.sim.metrics import MissionMetrics

#: (column title, metric field, digits) of the consecutive differences.
CONSECUTIVE_FIELDS = (
    ("duration s", "duration_s", 1),
    ("uplink Mbit/s", "mean_uplink_mbps", 2),
    ("NLoS pp", "nlos_distance_ratio_pct", 1),
)


def _signed(e: Estimate, digits: int) -> str:
    ci = (
        "" if e.ci_low is None or e.ci_high is None else f" [{e.ci_low:+.{digits}f}, {e.ci_high:+.{digits}f}]"
    )
    return f"{e.value:+.{digits}f}{ci}"


def consecutive_table(records: list[dict[str, MissionMetrics]], strategies: list[str]) -> str:
    """Markdown rows: each strategy minus the one before it, per test, over the tests where both
    arrived (paired t intervals)."""
    head = "| step | tests | " + " | ".join(t for t, _, _ in CONSECUTIVE_FIELDS) + " |"
    rows = [head, "|" + "---|" * (2 + len(CONSECUTIVE_FIELDS))]
    for before, after in itertools.pairwise(strategies):
        both = [r for r in records if r[before].arrived and r[after].arrived]
        if not both:
            rows.append(f"| {after} vs {before} | 0 | " + " | ".join("-" for _ in CONSECUTIVE_FIELDS) + " |")
            continue
        cells = [
            _signed(
                paired_difference(
                    [getattr(r[after], f) for r in both], [getattr(r[before], f) for r in both]
                ),
                digits,
            )
            for _, f, digits in CONSECUTIVE_FIELDS
        ]
        rows.append(f"| {after} vs {before} | {len(both)} | " + " | ".join(cells) + " |")
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out_dir", type=Path)
    parser.add_argument("--tests", type=int, default=None, help="the first N tests (default: all there are)")
    parser.add_argument("--strategies", default=None, help="comma-separated (default: the campaign's)")
    parser.add_argument(
        "--consecutive",
        action="store_true",
        help="add each strategy's paired difference to the one before it",
    )
    args = parser.parse_args(argv)
    records = []
    index = 0
    while args.tests is None or index < args.tests:
        path = record_path(args.out_dir, index)
        if not path.exists():
            if args.tests is not None:
                raise SystemExit(f"error: {path} is missing (the campaign has fewer than {args.tests} tests)")
            break
        rec = json.loads(path.read_text(encoding="utf-8"))
        if rec.get("checksum") != record_checksum(rec):
            raise SystemExit(f"error: {path} fails its checksum")
        records.append({s: MissionMetrics.from_dict(m) for s, m in rec["metrics"].items()})
        index += 1
    strategies = args.strategies.split(",") if args.strategies else list(records[0])
    unknown = [s for s in strategies if s not in records[0]]
    if unknown:
        raise SystemExit(
            f"error: the campaign has no strategy {unknown[0]!r}; it has {', '.join(records[0])}"
        )
    print(format_table1(build_summary(records, strategies)))
    if args.consecutive:
        print()
        print(consecutive_table(records, strategies))


if __name__ == "__main__":
    main()
