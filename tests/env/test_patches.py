"""Egocentric patches: the compiled gather equals the sample-by-sample rule of the module doc."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ecaaf.env.patches import egocentric_patch, egocentric_patches, patch_offsets_m


def _reference(
    raster: np.ndarray, cell_m: float, c: np.ndarray, n: int, step_m: float, outside: float
) -> np.ndarray:
    """Each sample on its own: the cell it falls in (the far edge is the last cell's), else ``outside``."""
    nx, ny = raster.shape
    off = patch_offsets_m(n, step_m)
    out = np.empty((n, n), dtype=np.float32)
    for i in range(n):
        for j in range(n):
            x, y = float(c[0]) + off[i], float(c[1]) + off[j]
            fx, fy = math.floor(x / cell_m), math.floor(y / cell_m)
            fx = nx - 1 if fx == nx and x <= nx * cell_m else fx
            fy = ny - 1 if fy == ny and y <= ny * cell_m else fy
            out[i, j] = raster[fx, fy] if 0 <= fx < nx and 0 <= fy < ny else outside
    return out


@pytest.mark.parametrize("seed", range(6))
def test_patches_equal_the_per_sample_rule(seed: int) -> None:
    rng = np.random.default_rng(seed)
    nx, ny = int(rng.integers(3, 60)), int(rng.integers(3, 60))
    cell = float(rng.choice([0.5, 1.0, 2.0]))
    rasters = (rng.uniform(0, 80, (nx, ny)), rng.uniform(0, 80, (nx, ny)))
    for _ in range(30):
        # centres inside, at the edges and beyond them
        c = np.array([rng.uniform(-20, nx * cell + 20), rng.uniform(-20, ny * cell + 20)])
        if rng.random() < 0.3:
            c[int(rng.integers(2))] = float(rng.choice([0.0, nx * cell, ny * cell]))
        n, step = int(rng.integers(1, 12)), float(rng.choice([0.5, 1.0, 3.0, 8.0]))
        got = egocentric_patches(rasters, cell, c, n, step, 99.0)
        for raster, patch in zip(rasters, got, strict=True):
            assert patch.dtype == np.float32 and patch.shape == (n, n)
            assert np.array_equal(patch, _reference(raster, cell, c, n, step, 99.0))
        assert np.array_equal(egocentric_patch(rasters[0], cell, c, n, step, 99.0), got[0])


def test_far_edge_belongs_to_the_last_cell() -> None:
    raster = np.arange(16, dtype=np.float64).reshape(4, 4)
    patch = egocentric_patch(raster, 1.0, np.array([3.0, 3.0]), 5, 1.0, -1.0)
    # samples at 1, 2, 3, 4 (the far edge: the last cell's) and 5 (beyond) per axis
    cells = [1, 2, 3, 3, None]
    want = [[-1.0 if i is None or j is None else raster[i, j] for j in cells] for i in cells]
    assert patch.tolist() == want
