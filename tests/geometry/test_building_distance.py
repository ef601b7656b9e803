"""Distance to the buildings of a raster: the ring search against the minimum over every cell."""

from __future__ import annotations

import numpy as np
import pytest

from ecaaf.errors import InputError
from ecaaf.geometry.building_distance import building_distance_m


def brute_force_m(heights: np.ndarray, cell_m: float, points: np.ndarray) -> np.ndarray:
    """Minimum over every building cell of the point-to-box distance (numpy, all pairs)."""
    ix, iy = np.nonzero(heights > 0)
    if ix.size == 0:
        return np.full(points.shape[0], np.inf)
    x0, y0, h = ix * cell_m, iy * cell_m, heights[ix, iy]
    p = points[:, None, :]
    dx = np.maximum.reduce([x0 - p[..., 0], np.zeros_like(x0 - p[..., 0]), p[..., 0] - (x0 + cell_m)])
    dy = np.maximum.reduce([y0 - p[..., 1], np.zeros_like(y0 - p[..., 1]), p[..., 1] - (y0 + cell_m)])
    dz = np.maximum(p[..., 2] - h, 0.0)
    return np.sqrt(dx**2 + dy**2 + dz**2).min(axis=1)


@pytest.mark.parametrize("seed", range(4))
def test_ring_search_equals_brute_force(seed: int) -> None:
    rng = np.random.default_rng(seed)
    cell = [1.0, 2.5, 0.7, 4.0][seed]
    heights = np.where(rng.random((30, 24)) < 0.08, rng.uniform(3.0, 40.0, (30, 24)), 0.0)
    size = np.array([30 * cell, 24 * cell])
    # inside the area, beyond its edges, inside buildings and right on roofs
    pts = np.column_stack(
        [rng.uniform(-10, size[0] + 10, 400), rng.uniform(-10, size[1] + 10, 400), rng.uniform(0, 60, 400)]
    )
    ix, iy = np.nonzero(heights > 0)
    roofs = np.column_stack([(ix + 0.5) * cell, (iy + 0.5) * cell, heights[ix, iy]])
    pts = np.vstack([pts, roofs, roofs - [0.0, 0.0, 1.0]])
    got = building_distance_m(heights, cell, pts)
    assert np.allclose(got, brute_force_m(heights, cell, pts), rtol=0, atol=1e-12)
    assert np.all(got[-2 * len(roofs) :] == 0.0)  # on a roof or inside: distance 0


def test_hand_computed_and_degenerate_cases() -> None:
    heights = np.zeros((10, 10))
    heights[4, 4] = 10.0  # the box [4, 5] x [4, 5] x [0, 10]
    pts = np.array([[1.0, 4.5, 5.0], [4.5, 4.5, 13.0], [7.0, 8.0, 14.0], [4.5, 4.5, 10.0]])
    # beside the wall: 3 m; above the roof: 3 m; off the corner: sqrt(2^2 + 3^2 + 4^2)
    assert np.allclose(building_distance_m(heights, 1.0, pts), [3.0, 3.0, np.sqrt(29.0), 0.0])
    assert np.all(np.isinf(building_distance_m(np.zeros((5, 5)), 1.0, pts)))  # no building at all
    assert building_distance_m(heights, 1.0, pts.reshape(2, 2, 3)).shape == (2, 2)
    with pytest.raises(InputError, match="NaN"):
        building_distance_m(heights, 1.0, np.array([[np.nan, 0.0, 0.0]]))
    with pytest.raises(InputError, match="cell_m"):
        building_distance_m(heights, 0.0, pts)
