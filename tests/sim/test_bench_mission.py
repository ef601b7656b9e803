"""The mission benchmark is registered and its memory probe reports MiB."""

from __future__ import annotations

import subprocess
import sys

import ecaaf.bench.mission as bm
from ecaaf.bench import BENCH_MODULES
from ecaaf.bench.harness import _REGISTRY


def test_mission_benchmark_registered() -> None:
    assert "ecaaf.bench.mission" in BENCH_MODULES
    assert "mission" in _REGISTRY
    assert set(bm.STRATEGIES) == {"baseline", "ecaaf", "globemap"}


def test_peak_rss_is_in_mib_and_not_inherited() -> None:
    """A fresh process that touches 256 MiB reports a peak between 256 MiB and 256 MiB + its
    interpreter and imports, although its parent (this pytest process) is larger: Linux carries
    ``ru_maxrss`` over fork + exec, which made a spawned worker report its parent's peak."""
    code = (
        "import numpy as np, ecaaf.experiments.campaign_worker as cw; a = np.ones(256 * 2**20 // 8); "
        "print(cw.worker_peak_rss_mib(), a.sum() > 0)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    peak_mib = float(out.stdout.split()[0])
    assert 256.0 <= peak_mib <= 256.0 + 400.0
