"""Make the test runner module importable in spawned worker processes (pool and Dask)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
SRC = HERE.parents[1] / "src"
# pytest runs with --import-mode=importlib, which does not put test folders on sys.path;
# the campaign resolves its runner by module name, in this process and in workers.
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))


@pytest.fixture(autouse=True)
def _worker_pythonpath(monkeypatch: pytest.MonkeyPatch) -> None:
    parts = [str(HERE), str(SRC), *filter(None, os.environ.get("PYTHONPATH", "").split(os.pathsep))]
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(parts))
    monkeypatch.delenv("ECAAF_TEST_FAIL_ON", raising=False)
