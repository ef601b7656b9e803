"""The comm benchmark is registered with the harness (running it is `ecaaf bench comm`)."""

from __future__ import annotations

import ecaaf.bench.comm  # noqa: F401  (registers on import)
from ecaaf.bench import BENCH_MODULES
from ecaaf.bench.harness import _REGISTRY


def test_comm_benchmark_registered() -> None:
    assert "ecaaf.bench.comm" in BENCH_MODULES
    assert "comm" in _REGISTRY
