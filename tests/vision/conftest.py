"""Shared fixtures: a one-building city with analytic answers, and the case-study city."""

from __future__ import annotations

import numpy as np
import pytest

from ecaaf.config import Scenario
from ecaaf.world.city import City, generate_manhattan, rasterize_boxes

#: one box x in [40, 60], y in [40, 60], 20 m tall, on a 100 m x 100 m map of 1 m cells
BOX = (40.0, 40.0, 60.0, 60.0, 20.0)


@pytest.fixture(scope="session")
def one_building() -> City:
    boxes = np.array([BOX])
    return City(1.0, rasterize_boxes(boxes, (100, 100), 1.0), boxes)


@pytest.fixture(scope="session")
def case_city() -> City:
    return generate_manhattan(Scenario())
