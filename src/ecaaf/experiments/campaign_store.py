"""A campaign's output directory: record paths, the checks that refuse mixing configurations, the tidy table."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any

from ecaaf.errors import InputError
from ecaaf.sim.metrics import NUMERIC_METRICS


def record_path(out_dir: Path, index: int) -> Path:
    return out_dir / "tests" / f"test_{index:05d}.json"


def load_record(path: Path, index: int, chash: str) -> dict[str, Any]:
    try:
        rec = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise InputError(f"{path}: unreadable test record ({err}); delete it to rerun that test") from None
    if not isinstance(rec, dict) or rec.get("config_hash") != chash or rec.get("test") != index:
        raise InputError(
            f"{path} was written by a different campaign configuration; use another --out directory"
        )
    return rec


def check_manifest(out_dir: Path, chash: str) -> None:
    path = out_dir / "manifest.json"
    if path.exists():
        try:
            old = json.loads(path.read_text(encoding="utf-8")).get("config_hash")
        except (OSError, ValueError, AttributeError):
            raise InputError(f"{path} is not a campaign manifest; use another --out directory") from None
        if old != chash:
            raise InputError(
                f"{out_dir} holds results of a different configuration (hash {str(old)[:12]} != "
                f"{chash[:12]}); use another --out directory or delete it"
            )
    elif (out_dir / "tests").exists():
        raise InputError(f"{out_dir}/tests exists without a manifest.json; use another --out directory")


def check_out_dir(out_dir: Path) -> None:
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"output directory {out_dir} is a file")
    for p in (out_dir / "tests", out_dir / "manifest.json"):
        if p.exists() and p.is_dir() != (p.name == "tests"):
            raise InputError(f"{p} has the wrong type for a campaign output")


def tidy_csv(records: list[dict[str, Any]], strategies: list[str]) -> str:
    """One row per (test, strategy); floats as exact round-trip reprs."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["test", "seed", "strategy", "end_reason", *NUMERIC_METRICS])
    for r in records:
        for s in strategies:
            m = r["metrics"][s]
            w.writerow([r["test"], r["seed"], s, m["end_reason"], *(_cell(m[k]) for k in NUMERIC_METRICS)])
    return buf.getvalue()


def _cell(v: Any) -> str:
    if isinstance(v, bool):
        return str(int(v))
    return repr(v)
