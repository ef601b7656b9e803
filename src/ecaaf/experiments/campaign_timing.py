"""Wall-clock and memory figures of a campaign, kept apart from its byte-identical records.

``timing/test_00007.json`` holds the wall time of one test and the peak resident memory of the
worker process that ran it; ``timing.json`` gathers them (issue 6 targets: the 20-test campaign
with 2 workers <= 5 min, peak memory per worker <= 1 GiB). A worker's peak RSS is its
process's high-water mark (``ru_maxrss``) so far, so it covers every test that worker ran.
"""

from __future__ import annotations

import json
import resource
import statistics
import sys
from pathlib import Path
from typing import Any

from ecaaf.io import atomic_write_text


def worker_peak_rss_mib() -> float:
    """Peak resident memory of this process so far, MiB (``ru_maxrss``: KiB on Linux, bytes on macOS)."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 2**20 if sys.platform == "darwin" else peak / 1024.0


def timing_path(out_dir: Path, index: int) -> Path:
    return out_dir / "timing" / f"test_{index:05d}.json"


def write_timing_summary(out: Path, indices: list[int]) -> None:
    """``timing.json`` from the per-test timings on file (tests finished by an older version may
    have none; they are left out and counted)."""
    tests: list[dict[str, Any]] = []
    for i in indices:
        try:
            tests.append(json.loads(timing_path(out, i).read_text(encoding="utf-8")))
        except (OSError, ValueError):
            continue
    doc: dict[str, Any] = {
        "tests": tests,
        "tests_timed": len(tests),
        "tests_untimed": len(indices) - len(tests),
    }
    if tests:
        walls = [float(t["wall_s"]) for t in tests]
        doc["test_wall_s_median"] = statistics.median(walls)
        doc["test_wall_s_total"] = sum(walls)
        doc["worker_peak_rss_mib_max"] = max(float(t["worker_peak_rss_mib"]) for t in tests)
    atomic_write_text(out / "timing.json", json.dumps(doc, sort_keys=True, indent=2) + "\n")
