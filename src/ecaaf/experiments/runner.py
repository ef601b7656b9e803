"""The campaign's default mission runner (paper Sec. V-B): one test = one city, one
start/destination pair, every configured strategy.

:func:`run_campaign_test` is the runner contract of :func:`ecaaf.experiments.campaign.run_campaign`
(``"ecaaf.experiments.runner:run_campaign_test"``): a module-level function that worker processes
import by name. With ``campaign.missions_per_city = N > 1`` a test is mission ``i % N`` of its
city: each strategy first flies the city's earlier missions in sequence, each from the previous
one's map (:mod:`ecaaf.mapping.mapfile`), then the test's mission from the last one's map (a test
stays independent of the others, so tests run in parallel and resume as before, at the price of
flying a city's mission k again for each later one).
"""

from __future__ import annotations

import dataclasses
import time

from ecaaf.config import Scenario
from ecaaf.experiments.campaign import city_mission_scenario
from ecaaf.experiments.endpoints import mission_endpoints
from ecaaf.mapping.mapfile import MapState
from ecaaf.sim.metrics import MissionMetrics, compute_metrics
from ecaaf.sim.mission import Mission, run_mission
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
    # Map reuse (campaign.missions_per_city = N): this test is mission k of its city; the
    # missions before it fly first, each from the previous one's map, and this one from theirs.
    k = test_index % scenario.campaign.missions_per_city
    earlier = [city_mission_scenario(scenario, city, j) for j in range(k)]
    out: dict[str, MissionMetrics] = {}
    for name in scenario.mission.strategies:
        prior: MapState | None = None
        for sc in earlier:
            m = Mission(sc, city, *mission_endpoints(sc, city), name, prior)
            m.run()
            prior = m.map_state()
        t0 = time.perf_counter()
        result = run_mission(scenario, city, start, goal, name, prior)
        wall_s = time.perf_counter() - t0
        out[name] = dataclasses.replace(
            compute_metrics(result, city), wall_s=wall_s, safety=compute_safety(result, city, scenario.uav)
        )
    return out
