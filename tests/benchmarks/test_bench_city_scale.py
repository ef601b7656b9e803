"""The city-scale benchmark is registered and flies the problems it names (running it is
``python -m benchmarks city-scale``)."""

from __future__ import annotations

import numpy as np

from benchmarks.city_scale import SIM_S, _problem
from benchmarks.harness import available


def test_registered() -> None:
    assert "city-scale" in available()


def test_district_problem_is_the_shipped_scenario_cut_at_sim_s() -> None:
    sc, city, start, goal = _problem("district-2km")
    assert (sc.area.size_x_m, sc.area.size_y_m) == (2000.0, 2000.0)
    assert len(city.stations) == 7
    assert sc.handover.mode == "a3"
    assert sc.mission.time_limit_s == SIM_S
    assert abs(float(np.linalg.norm(np.asarray(goal)[:2] - np.asarray(start)[:2])) - 1500.0) < 1.0
    small, *_ = _problem("case-study-400m")
    assert (small.area.size_x_m, small.mission.time_limit_s) == (400.0, SIM_S)
