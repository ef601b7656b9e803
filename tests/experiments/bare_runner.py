"""A campaign runner that leaves out the safety figures (not part of the package): the straight
runner's metrics without ``MissionMetrics.safety``, which every record needs."""

from __future__ import annotations

import dataclasses

from straight_runner import run_straight_test

from ecaaf.config import Scenario
from ecaaf.sim.metrics import MissionMetrics


def run_bare_test(scenario: Scenario, test_index: int) -> dict[str, MissionMetrics]:
    return {
        k: dataclasses.replace(m, safety=None) for k, m in run_straight_test(scenario, test_index).items()
    }
