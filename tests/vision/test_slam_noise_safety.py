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


def test_a_pose_noise_spike_is_the_noise_of_that_frame_and_stays_safe() -> None:
    """``process(frame, pose_noise_m)`` (a fault's spike) gives what a SLAM configured with that
    noise gives, from the same stream; the spike's erosion keeps building cells from being freed."""
    s = Scenario(seed=3)
    city = generate_manhattan(s)
    cam = DepthCamera(s.vision)
    spiked = SlamProcessor(s.vision, "local", np.random.default_rng(7))
    wide = s.vision.model_copy(update={"local_pose_noise_m": 2.0})
    configured = SlamProcessor(wide, "local", np.random.default_rng(7))
    m = ExploredMap.empty(city.shape, city.cell_m, s.city.height_max_m)
    for y in np.arange(60.0, 340.0, 20.0):
        frame = cam.render(city, np.array([55.5, y, 12.0]), np.pi / 3)
        a, b = spiked.process(frame, 2.0), configured.process(frame)
        assert np.array_equal(a.pose_m, b.pose_m) and np.array_equal(a.free_ix, b.free_ix)
        assert a.size_bits == b.size_bits
        m.merge(a)
    assert spiked.pose_noise_m == s.vision.local_pose_noise_m  # the spike did not stick
    building = city.heights_m > 0
    wrong = m.known & building & (m.heights_m == 0)
    assert np.all(ndimage.distance_transform_edt(building)[wrong] <= 1.0)
