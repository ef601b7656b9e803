"""The campaign's default mission runner (paper Sec. V-B): one test = one city, one
start/destination pair, every configured strategy.

:func:`run_campaign_test` is the runner contract of :func:`ecaaf.experiments.campaign.run_campaign`
(``"ecaaf.experiments.runner:run_campaign_test"``): a module-level function that worker processes
import by name.
"""

from __future__ import annotations

import dataclasses
import time

from ecaaf.config import Scenario
from ecaaf.experiments.endpoints import mission_endpoints
from ecaaf.sim.metrics import MissionMetrics, compute_metrics
from ecaaf.sim.mission import run_mission
from ecaaf.sim.safety import compute_safety
from ecaaf.world import build_city


def run_campaign_test(scenario: Scenario, test_index: int) -> dict[str, MissionMetrics]:
    """Fly every strategy of one campaign test.

    Args:
        scenario: the test's own scenario (derived seed, ``mission.start_m``/``destination_m``
            filled in by the campaign).
        test_index: the test's index in the campaign (the scenario already carries what it
            changes; kept for the runner contract).

    Returns:
        Per strategy name (``scenario.mission.strategies``, in order), its
        :class:`~ecaaf.sim.metrics.MissionMetrics` with ``wall_s`` set to the mission's wall time, s,
        and ``safety`` to its safety figures on the true city (:func:`ecaaf.sim.safety.compute_safety`).
    """
    city = build_city(scenario)
    start, goal = mission_endpoints(scenario, city)
    out: dict[str, MissionMetrics] = {}
    for name in scenario.mission.strategies:
        t0 = time.perf_counter()
        result = run_mission(scenario, city, start, goal, name)
        wall_s = time.perf_counter() - t0
        out[name] = dataclasses.replace(
            compute_metrics(result, city), wall_s=wall_s, safety=compute_safety(result, city, scenario.uav)
        )
    return out
