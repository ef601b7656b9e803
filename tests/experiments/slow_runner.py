"""A campaign runner for the stop-signal tests (not part of the package): the straight runner's
results after a pause, so that a signal can arrive while a test runs.

``ECAAF_TEST_MARKERS=<dir>``: each test touches ``<dir>/started_<test>_<pid>`` when it starts.
``ECAAF_TEST_SLEEP_S=<s>``: the pause, s. ``ECAAF_TEST_SOLVE=1``: spend the pause in IPOPT solves
(CasADi catches an interrupt inside a solve, reports the solve failed and carries on) instead
of sleeping. The results do not depend on the pause.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from straight_runner import run_straight_test

from ecaaf.config import Scenario
from ecaaf.sim.metrics import MissionMetrics


def _solve_for(seconds: float) -> None:
    import casadi as ca

    n = 60  # small: each solve is short, the process spends nearly all its time inside IPOPT
    x = ca.MX.sym("x", n)
    objective = ca.sumsqr(x - 1) + 100 * ca.sum1(ca.sin(x) ** 4)
    g = ca.vertcat(*[x[i] ** 2 + x[i + 1] ** 2 for i in range(n - 1)])
    opts = {"ipopt.print_level": 0, "print_time": 0, "ipopt.sb": "yes", "ipopt.tol": 1e-12}
    solver = ca.nlpsol("s", "ipopt", {"x": x, "f": objective, "g": g}, opts)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        solver(x0=[3.0] * n, lbg=0.5, ubg=4.0)


def run_slow_test(scenario: Scenario, test_index: int) -> dict[str, MissionMetrics]:
    markers = os.environ.get("ECAAF_TEST_MARKERS")
    if markers:
        (Path(markers) / f"started_{test_index}_{os.getpid()}").touch()
    pause_s = float(os.environ.get("ECAAF_TEST_SLEEP_S", "0"))
    if os.environ.get("ECAAF_TEST_SOLVE") == "1":
        _solve_for(pause_s)
    else:
        time.sleep(pause_s)
    return run_straight_test(scenario, test_index)
