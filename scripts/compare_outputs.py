"""Compare a case-study or campaign output folder with a reference one: are the results the same bits?

    .venv/bin/python scripts/compare_outputs.py REF_DIR NEW_DIR

- traces, ``per_test.csv``, ``table1.txt`` and every other result file: byte-identical, except
  that a CSV file may gain columns (a new record field, e.g. the trace's ``camera_yaw_rad``):
  then every column the reference has must keep its text, row by row;
- JSON files (``metrics.json``, ``summary.json``, test records): equal but for ``config_hash``;
  their ``scenario`` block may gain keys (new settings at their old values), while every key the
  reference has must keep its value;
- figures (``*.png``) and wall-clock files (``timing.json``, ``timing/``, ``manifest.json``)
  are not compared.

Prints each difference and IDENTICAL or the count; exit code 1 on any difference.
"""

from __future__ import annotations

import csv
import filecmp
import json
import sys
from pathlib import Path
from typing import Any

SKIPPED_NAMES = {"timing.json", "manifest.json"}


def _scenario_differences(ref: Any, new: Any, path: str) -> list[str]:
    if isinstance(ref, dict):
        if not isinstance(new, dict):
            return [f"DIFF {path}"]
        out = []
        for key, value in ref.items():
            if key not in new:
                out.append(f"GONE {path}.{key}")
            else:
                out.extend(_scenario_differences(value, new[key], f"{path}.{key}"))
        return out
    return [] if ref == new else [f"DIFF {path}: {ref!r} -> {new!r}"]


def _csv_differences(ref: Path, new: Path, rel: Path) -> list[str]:
    """A CSV that differs in bytes: equal if the new one only gained columns."""
    with ref.open(newline="") as fa, new.open(newline="") as fb:
        a, b = list(csv.reader(fa)), list(csv.reader(fb))
    if not a or not b or len(a) != len(b):
        return [f"DIFF {rel}"]
    idx = {name: k for k, name in enumerate(b[0])}
    gone = [name for name in a[0] if name not in idx]
    if gone or len(set(a[0])) != len(a[0]):
        return [f"DIFF {rel} (columns {gone or a[0]})"]
    cols = [idx[name] for name in a[0]]
    for row_a, row_b in zip(a[1:], b[1:], strict=True):
        if len(row_b) != len(b[0]) or row_a != [row_b[k] for k in cols]:
            return [f"DIFF {rel}"]
    return []


def compare(ref_dir: Path, new_dir: Path) -> list[str]:
    """Every difference between the result files of ``ref_dir`` and ``new_dir``."""
    problems: list[str] = []
    for f in sorted(p for p in ref_dir.rglob("*") if p.is_file()):
        rel = f.relative_to(ref_dir)
        if rel.suffix == ".png" or rel.name in SKIPPED_NAMES or "timing" in rel.parts:
            continue
        g = new_dir / rel
        if not g.exists():
            problems.append(f"MISSING {rel}")
        elif rel.suffix == ".json":
            a, b = json.loads(f.read_text()), json.loads(g.read_text())
            for d in (a, b):
                d.pop("config_hash", None)
            scenario_a, scenario_b = a.pop("scenario", {}), b.pop("scenario", {})
            if a != b:
                problems.append(f"DIFF {rel} (outside scenario and config_hash)")
            problems.extend(f"{rel}: {p}" for p in _scenario_differences(scenario_a, scenario_b, "scenario"))
        elif not filecmp.cmp(f, g, shallow=False):
            problems.extend(_csv_differences(f, g, rel) if rel.suffix == ".csv" else [f"DIFF {rel}"])
    return problems


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print("usage: compare_outputs.py REF_DIR NEW_DIR", file=sys.stderr)
        return 2
    problems = compare(Path(argv[0]), Path(argv[1]))
    for p in problems:
        print(p)
    print("IDENTICAL" if not problems else f"{len(problems)} DIFFERENCES")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
