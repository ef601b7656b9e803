"""A campaign's output directory: record paths, the records' checksums and structural checks,
the checks that refuse mixing configurations, the tidy table.

A test record carries ``checksum``, the SHA-256 of its canonical content (:func:`record_checksum`:
every other key, as compact JSON with sorted keys). A record is reused only when it parses,
has the structure the campaign writes (its test index, the configuration hash, a seed, two
endpoints, one metrics record per strategy that reads back as a ``MissionMetrics`` with the
same values and types, one block of safety figures per strategy that reads back as a
``MissionSafety``) and its checksum matches: an edited record would otherwise change
Table 1 silently.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ecaaf.config import FAULT_KINDS
from ecaaf.errors import InputError
from ecaaf.sim.metrics import NUMERIC_METRICS, MissionMetrics
from ecaaf.sim.safety import MissionSafety

CHECKSUM_KEY = "checksum"


class InvalidRecord(InputError):
    """A test record that cannot be reused (unreadable, malformed, tampered, or of another
    configuration); the message names the file and what is wrong."""


def record_path(out_dir: Path, index: int) -> Path:
    return out_dir / "tests" / f"test_{index:05d}.json"


def record_checksum(record: dict[str, Any]) -> str:
    """SHA-256 of the record's canonical content: every key but the checksum, compact JSON,
    sorted keys, floats as their exact round-trip reprs."""
    body = {k: v for k, v in record.items() if k != CHECKSUM_KEY}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def seal_record(record: dict[str, Any]) -> dict[str, Any]:
    """The record with its checksum set (in place; returned for convenience)."""
    record.pop(CHECKSUM_KEY, None)
    record[CHECKSUM_KEY] = record_checksum(record)
    return record


def _point(v: Any) -> bool:
    return (
        isinstance(v, list)
        and len(v) == 2
        and all(isinstance(c, int | float) and not isinstance(c, bool) and math.isfinite(c) for c in v)
    )


def record_problem(rec: Any, index: int, chash: str, strategies: Sequence[str]) -> str | None:
    """What makes ``rec`` unusable as test ``index``'s record of the configuration ``chash``;
    None for a valid record (module doc)."""
    if not isinstance(rec, dict):
        return f"not a JSON object but a {type(rec).__name__}"
    for key in ("test", "seed", "start_m", "destination_m", "metrics", "safety", "config_hash", CHECKSUM_KEY):
        if key not in rec:
            return f"no {key!r}"
    if rec["config_hash"] != chash:
        return "written by a different campaign configuration"
    if type(rec["test"]) is not int or rec["test"] != index:
        return f"'test' is {rec['test']!r}, not {index}"
    if type(rec["seed"]) is not int or rec["seed"] < 0:
        return f"'seed' is {rec['seed']!r}, not a seed"
    for key in ("start_m", "destination_m"):
        if not _point(rec[key]):
            return f"{key!r} is not an (x, y) pair of finite numbers"
    metrics = rec["metrics"]
    if not isinstance(metrics, dict) or sorted(metrics) != sorted(strategies):
        got = sorted(metrics) if isinstance(metrics, dict) else type(metrics).__name__
        return f"'metrics' has {got}, expected the strategies {list(strategies)}"
    for name in strategies:
        m = metrics[name]
        if not isinstance(m, dict):
            return f"metrics of {name!r} are not an object"
        try:
            back = MissionMetrics.from_dict(m).to_dict()
        except (InputError, TypeError, ValueError, OverflowError) as err:
            return f"metrics of {name!r}: {err}"
        for k in NUMERIC_METRICS:
            v = m.get(k)
            if not isinstance(v, int | float) or not math.isfinite(v):
                return f"metrics of {name!r}: {k} is {v!r}, not a finite number"
        if back != m or any(type(back[k]) is not type(m[k]) for k in back):
            return f"metrics of {name!r} do not read back as a MissionMetrics record"
        if m.get("strategy") != name:
            return f"metrics of {name!r} are those of {m.get('strategy')!r}"
    safety = rec["safety"]
    if not isinstance(safety, dict) or sorted(safety) != sorted(strategies):
        got = sorted(safety) if isinstance(safety, dict) else type(safety).__name__
        return f"'safety' has {got}, expected the strategies {list(strategies)}"
    for name in strategies:
        try:
            back = MissionSafety.from_dict(safety[name]).to_dict()
        except (InputError, TypeError, ValueError) as err:
            return f"safety figures of {name!r}: {err}"
        if back != safety[name]:
            return f"safety figures of {name!r} do not read back as a MissionSafety record"
    if not isinstance(rec[CHECKSUM_KEY], str) or rec[CHECKSUM_KEY] != record_checksum(rec):
        return "checksum mismatch (the record was edited or damaged)"
    return None


def load_record(path: Path, index: int, chash: str, strategies: Sequence[str]) -> dict[str, Any]:
    """Test ``index``'s record from ``path``, checked (:func:`record_problem`); raises
    :class:`InvalidRecord` naming the file."""
    try:
        rec = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError) as err:
        reason = "nested too deeply" if isinstance(err, RecursionError) else str(err).splitlines()[0]
        raise InvalidRecord(f"{path}: unreadable test record ({reason})") from None
    problem = record_problem(rec, index, chash, strategies)
    if problem is not None:
        raise InvalidRecord(f"{path}: invalid test record: {problem}")
    return rec


def check_manifest(out_dir: Path, chash: str, format_version: int) -> None:
    """Refuse a directory that holds another configuration's results, or records of another
    format (``format_version``: the campaign's record format; an older record lacks what this
    version writes, so it is rerun in a new directory, never mixed)."""
    path = out_dir / "manifest.json"
    if path.exists():
        try:
            manifest = json.loads(path.read_text(encoding="utf-8"))
            old, old_format = manifest.get("config_hash"), manifest.get("format")
        except (OSError, ValueError, AttributeError, RecursionError):
            raise InputError(f"{path} is not a campaign manifest; use another --out directory") from None
        if old_format != format_version:
            raise InputError(
                f"{out_dir} holds campaign records of format {old_format} (this ecaaf writes format "
                f"{format_version}, whose records also carry each mission's safety figures); rerun "
                "the campaign into another --out directory, or delete this one"
            )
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


#: The scalar safety figures of ``safety.csv``, in order (then per fault kind: injected, survived, steps).
SAFETY_COLUMNS: tuple[str, ...] = (
    "min_clearance_m",
    "min_altitude_m",
    "max_altitude_m",
    "altitude_violations",
    "max_speed_excess_mps",
    "overspeed_steps",
    "collisions",
    "steps",
    "steps_shifted",
    "steps_brake",
    "steps_onboard",
    "messages_lost",
    "edge_timeouts",
)


def safety_csv(records: list[dict[str, Any]], strategies: list[str]) -> str:
    """One row per (test, strategy) of the safety figures; an empty cell for no clearance (a city
    without buildings) and, per fault kind, its injected / survived / active-step counts."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    per_kind = [f"{kind}_{k}" for kind in FAULT_KINDS for k in ("injected", "survived", "steps")]
    w.writerow(["test", "seed", "strategy", "end_reason", *SAFETY_COLUMNS, *per_kind])
    for r in records:
        for s in strategies:
            f = r["safety"][s]
            tallies = [
                f["faults"].get(kind, {}).get(k, 0)
                for kind in FAULT_KINDS
                for k in ("injected", "survived", "steps")
            ]
            cells = ["" if f[k] is None else _cell(f[k]) for k in SAFETY_COLUMNS]
            w.writerow([r["test"], r["seed"], s, r["metrics"][s]["end_reason"], *cells, *tallies])
    return buf.getvalue()


def _cell(v: Any) -> str:
    if isinstance(v, bool):
        return str(int(v))
    return repr(v)
