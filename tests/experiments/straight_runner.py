"""A small deterministic mission runner for the campaign tests (not part of the package).

Each strategy flies the straight line from start to destination at its own altitude and a
speed jittered from ``scenario.rng``; the true link is NLoS where the BS-UAV segment passes
below a roof. It produces real traces and goes through ``compute_metrics``, so the campaign
machinery is exercised end to end. ``ECAAF_TEST_FAIL_ON=<i>`` makes test i raise.
"""

from __future__ import annotations

import dataclasses
import os
import time

import numpy as np

from ecaaf.config import Scenario
from ecaaf.sim.metrics import MissionMetrics, compute_metrics
from ecaaf.sim.safety import compute_safety
from ecaaf.sim.trace import MissionResult, TraceRecorder
from ecaaf.world import build_city

_PLAN = {"baseline": (15.0, 5.0), "ecaaf": (35.0, 8.0), "globemap": (45.0, 9.0)}


def run_straight_test(scenario: Scenario, test_index: int) -> dict[str, MissionMetrics]:
    if os.environ.get("ECAAF_TEST_FAIL_ON") == str(test_index):
        raise RuntimeError(f"injected failure in test {test_index}")
    city = build_city(scenario)
    assert scenario.mission.start_m is not None and scenario.mission.destination_m is not None
    a, b = np.array(scenario.mission.start_m), np.array(scenario.mission.destination_m)
    bs = city.stations[0].position_m
    dt = scenario.mission.dt_s
    out = {}
    for name in scenario.mission.strategies:
        t0 = time.perf_counter()
        z, v = _PLAN[name]
        v *= scenario.rng("straight-runner", name).uniform(0.9, 1.1)
        length = float(np.linalg.norm(b - a))
        steps = max(1, int(np.ceil(length / (v * dt))))
        rec = TraceRecorder()
        u = (b - a) / length
        for k in range(steps + 1):
            s = min(k * v * dt, length)
            p = np.array([*(a + s * u), z])
            w = np.linspace(0.0, 1.0, 24)[1:-1, None]
            seg = bs + w * (p - bs)
            nlos = bool(np.any(city.height_at(seg[:, :2]) >= seg[:, 2]))
            moving = k < steps
            rec.append(
                t_s=k * dt,
                x_m=p[0],
                y_m=p[1],
                z_m=z,
                vx_mps=v * u[0] if moving else 0.0,
                vy_mps=v * u[1] if moving else 0.0,
                vz_mps=0.0,
                serving_bs=0,
                true_state=2 if nlos else 0,
                predicted_state=1,
                uplink_bps=8e6 if nlos else 20e6,
                downlink_bps=50e6,
                downlink_sinr_db=10.0,
                mode=1 if nlos else 0,
                update_rate_hz=10.0,
                speed_limit_mps=v,
                coverage=0.5,
                solver_status=0,
                fallback=False,
            )
        result = MissionResult(name, rec.freeze(), "arrived", "reached the destination")
        # Timed like the package's runner, so the campaign's timing files get per-strategy figures.
        out[name] = dataclasses.replace(
            compute_metrics(result, city),
            wall_s=time.perf_counter() - t0,
            safety=compute_safety(result, city, scenario.uav),
        )
    return out
