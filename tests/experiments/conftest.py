"""Make the test runner module importable in spawned worker processes (pool and Dask)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
SRC = HERE.parents[1] / "src"


@pytest.fixture(autouse=True)
def _worker_pythonpath(monkeypatch: pytest.MonkeyPatch) -> None:
    parts = [str(HERE), str(SRC), *filter(None, os.environ.get("PYTHONPATH", "").split(os.pathsep))]
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(parts))
    monkeypatch.delenv("ECAAF_TEST_FAIL_ON", raising=False)
