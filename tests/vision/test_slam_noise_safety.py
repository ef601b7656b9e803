"""Noisy onboard SLAM must never claim a building cell free (the error that flies into walls)."""

import numpy as np
import pytest
from scipy import ndimage

from ecaaf.config import Scenario
from ecaaf.mapping.explored import ExploredMap
from ecaaf.vision.camera import DepthCamera
from ecaaf.vision.slam import SlamProcessor
from ecaaf.world.city import generate_manhattan


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_noisy_frames_never_mark_building_cells_free(seed: int) -> None:
    s = Scenario(seed=seed)
    city = generate_manhattan(s)
    cam = DepthCamera(s.vision)
    slam = SlamProcessor(s.vision, "local", np.random.default_rng(seed))
    m = ExploredMap.empty(city.shape, city.cell_m, s.city.height_max_m)
    # fly low along a street next to walls, looking along it and diagonally at the walls
    for y in np.arange(60.0, 340.0, 7.0):
        for yaw in (np.pi / 2, np.pi / 3, 2 * np.pi / 3):
            m.merge(slam.process(cam.render(city, np.array([55.5, y, 12.0]), yaw)))
    building = city.heights_m > 0
    assert m.known.any()
    # A pose error shifts whole frames; ground seen at the foot of a wall far away can still land
    # in the wall's own outermost cells. It must never reach deeper into a building: the
    # mission's stop-before-unobserved rule keeps a safety margin (3 m) from such a ring.
    wrong = m.known & building & (m.heights_m == 0)
    depth_cells = ndimage.distance_transform_edt(building)
    assert np.all(depth_cells[wrong] <= 1.0)
    # Few of them: relative to the building cells observed at all (not the known ones, which a
    # wall hit above a wrong exact height now voids, so that count shrinks as the map gets safer).
    assert wrong.sum() < 0.02 * (m.observed & building).sum()
    assert m.coverage() > 0
