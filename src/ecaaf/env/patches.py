"""Egocentric patches of a raster: what the UAV's policy sees of a map around itself.

A patch is ``n x n`` samples on a square lattice of pitch ``step_m`` centred on the UAV's (x, y)
and aligned with the area's axes (x along the first index, y along the second, as the rasters
are): sample ``(i, j)`` lies at ``centre + ((i - (n - 1) / 2) step, (j - (n - 1) / 2) step)``
and takes the value of the raster cell it falls in (nearest cell, no interpolation: a wall is a
wall), or ``outside`` beyond the area's edges.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def patch_offsets_m(n: int, step_m: float) -> FloatArray:
    """The lattice offsets (n,) of one axis from the centre, m."""
    return (np.arange(n, dtype=np.float64) - (n - 1) / 2.0) * step_m


def patch_points_m(center_xy_m: FloatArray, n: int, step_m: float) -> FloatArray:
    """The (n, n, 2) sample positions of the patch around ``center_xy_m``, m."""
    off = patch_offsets_m(n, step_m)
    x = float(center_xy_m[0]) + off
    y = float(center_xy_m[1]) + off
    return np.stack(np.meshgrid(x, y, indexing="ij"), axis=-1)


def egocentric_patch(
    raster: NDArray[np.floating],
    cell_m: float,
    center_xy_m: FloatArray,
    n: int,
    step_m: float,
    outside: float,
) -> NDArray[np.float32]:
    """The (n, n) float32 patch of ``raster`` (nx, ny; cells of ``cell_m``) around ``center_xy_m``."""
    nx, ny = raster.shape
    off = patch_offsets_m(n, step_m)
    fx = np.floor((float(center_xy_m[0]) + off) / cell_m).astype(np.intp)
    fy = np.floor((float(center_xy_m[1]) + off) / cell_m).astype(np.intp)
    # the area's far edge belongs to its last cell (City.cell_of)
    sx, sy = nx * cell_m, ny * cell_m
    fx[(fx == nx) & (float(center_xy_m[0]) + off <= sx)] = nx - 1
    fy[(fy == ny) & (float(center_xy_m[1]) + off <= sy)] = ny - 1
    in_x = (fx >= 0) & (fx < nx)
    in_y = (fy >= 0) & (fy < ny)
    out = np.full((n, n), outside, dtype=np.float32)
    out[np.ix_(in_x, in_y)] = raster[np.ix_(fx[in_x], fy[in_y])]
    return out
