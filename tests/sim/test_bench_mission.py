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


def test_peak_rss_is_in_mib() -> None:
    """The probe equals the kernel's own peak-RSS counter (VmHWM, KiB in /proc/self/status) in
    MiB, read right after touching 256 MiB (the unit conversion of ru_maxrss is what could be
    wrong; the absolute peak depends on whether numba compiled at import, so it is not fixed)."""
    code = (
        "import numpy as np, ecaaf.bench.mission as bm; a = np.ones(256 * 2**20 // 8); "
        "hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM')][0].split()[1]; "
        "print(bm._maxrss_mib(), int(hwm) / 1024, a.sum() > 0)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    peak_mib, hwm_mib = (float(v) for v in out.stdout.split()[:2])
    assert peak_mib >= 256.0
    assert abs(peak_mib - hwm_mib) <= 4.0
