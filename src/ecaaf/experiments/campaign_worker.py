"""Campaign worker processes: their thread budget, and the wall-clock and memory figures of a
campaign, kept apart from its byte-identical records.

Threads: the numba kernels run parallel loops over independent elements or fixed chunks, so
their results do not depend on the thread count; ``W`` worker processes on ``C`` cores each get
``max(1, C // W)`` numba threads. More would oversubscribe the cores: a parallel call over the
one to three segments of a step then waits for a descheduled thread (measured on a loaded
2-core machine, campaign test 8, ECAAF: the trace row's one-segment radio-map query took 1.7 to
2.1 ms per step with 2 numba threads, 0.4 ms with 1).

``timing/test_00007.json`` holds the wall time of one test, the peak resident memory of the
worker process that ran it and, where the runner timed them (the default one does), each
strategy's mission wall time and simulated time; ``timing.json`` gathers them, with each
strategy's real-time factor over the campaign, measured under the campaign's own load (``W``
workers share the cores). Issue 6 targets: RTF >= 20 per strategy, the 20-test campaign with 2
workers <= 5 min, peak memory per worker <= 1 GiB. A worker's peak RSS is its process's own
high-water mark (``VmHWM``; see :func:`worker_peak_rss_mib`) so far, so it covers every test
that worker ran.
"""

from __future__ import annotations

import json
import os
import resource
import signal
import statistics
import sys
import threading
import time
from pathlib import Path
from typing import Any

from ecaaf.io import atomic_write_text


def available_cores() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def threads_per_worker(workers: int, cores: int | None = None) -> int:
    """Numba threads for each of ``workers`` processes sharing ``cores`` cores (module doc)."""
    return max(1, (available_cores() if cores is None else cores) // max(1, workers))


def init_worker(numba_threads: int, parent_pid: int | None = None) -> None:
    """Process-pool initializer: cap the worker's numba thread pool (results are unaffected);
    ignore SIGINT (the parent gets it too from the terminal and stops the pool) and, given the
    parent's pid, exit as soon as the parent is gone (no orphan outlives a killed campaign)."""
    import numba

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if parent_pid is not None:
        threading.Thread(
            target=_exit_with_parent, args=(parent_pid,), name="ecaaf-parent", daemon=True
        ).start()

    ceiling = int(getattr(numba.config, "NUMBA_NUM_THREADS", numba_threads))  # the pool's size
    numba.set_num_threads(max(1, min(numba_threads, ceiling)))


PARENT_POLL_S = 1.0  # how often a worker checks that its parent is alive, s


def _exit_with_parent(parent_pid: int) -> None:
    while os.getppid() == parent_pid:
        time.sleep(PARENT_POLL_S)
    os._exit(143)  # the parent is gone: nobody will read this worker's results


def numba_threads_in_use() -> int:
    import numba

    return int(numba.get_num_threads())


def worker_peak_rss_mib() -> float:
    """Peak resident memory of this process so far, MiB.

    Linux: ``VmHWM`` of /proc/self/status, the high-water mark of this process's own memory.
    Not ``ru_maxrss``: Linux carries it over from the parent through fork + exec, so a worker
    spawned by a 700 MiB parent reported 700 MiB after touching 300. Elsewhere ``ru_maxrss``
    (bytes on macOS, KiB otherwise).
    """
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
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
        doc["real_time_factor"] = _real_time_factors(tests)
    atomic_write_text(out / "timing.json", json.dumps(doc, sort_keys=True, indent=2) + "\n")


def _real_time_factors(tests: list[dict[str, Any]]) -> dict[str, dict[str, float]]:
    """Per strategy over the timed missions: simulated s / wall s of all of them together
    (``rtf``), and the median and minimum of the missions' own factors."""
    per: dict[str, list[tuple[float, float]]] = {}
    for t in tests:
        for name, m in t.get("missions", {}).items():
            per.setdefault(name, []).append((float(m["sim_s"]), float(m["wall_s"])))
    out: dict[str, dict[str, float]] = {}
    for name, runs in sorted(per.items()):
        own = [sim / wall for sim, wall in runs if wall > 0]
        out[name] = {
            "missions": float(len(runs)),
            "rtf": sum(sim for sim, _ in runs) / max(sum(wall for _, wall in runs), 1e-12),
            "rtf_median": statistics.median(own) if own else float("nan"),
            "rtf_min": min(own) if own else float("nan"),
        }
    return out
