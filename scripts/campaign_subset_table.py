"""Table 1 and the paired differences of a subset of a finished campaign: its first N tests and
some of its strategies (the 20-test table of a 100-test campaign; the paper's three strategies of
a four-strategy one), from the records as written, checksums verified.

    .venv/bin/python scripts/campaign_subset_table.py OUT_DIR [--tests N] [--strategies a,b,c]

A test's missions do not depend on the campaign's test count or on the other strategies flown
(each draws from its own streams of the test's seed), so the subset is the campaign that asked
for it would have been.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ecaaf.experiments.campaign_store import record_checksum, record_path
from ecaaf.experiments.report import build_summary, format_table1
from ecaaf.sim.metrics import MissionMetrics


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out_dir", type=Path)
    parser.add_argument("--tests", type=int, default=None, help="the first N tests (default: all there are)")
    parser.add_argument("--strategies", default=None, help="comma-separated (default: the campaign's)")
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
    print(format_table1(build_summary(records, strategies)))


if __name__ == "__main__":
    main()
