"""Egocentric patches of a raster: what the UAV's policy sees of a map around itself.

A patch is ``n x n`` samples on a square lattice of pitch ``step_m`` centred on the UAV's (x, y)
and aligned with the area's axes (x along the first index, y along the second, as the rasters
are): sample ``(i, j)`` lies at ``centre + ((i - (n - 1) / 2) step, (j - (n - 1) / 2) step)``
and takes the value of the raster cell it falls in (nearest cell, no interpolation: a wall is a
wall), or ``outside`` beyond the area's edges. Coarse patches (the radio belief's) are centred on
:func:`lattice_center_m` instead, so that they are recomputed only when the UAV moves to the next
lattice cell or the belief changes.
"""

from __future__ import annotations

import math

import numba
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


def egocentric_patches(
    rasters: tuple[NDArray[np.floating], ...],
    cell_m: float,
    center_xy_m: FloatArray,
    n: int,
    step_m: float,
    outside: float,
) -> tuple[NDArray[np.float32], ...]:
    """The (n, n) float32 patches of ``rasters`` (each (nx, ny), cells of ``cell_m``, one shape)
    around ``center_xy_m`` (compiled: the observation reads two of them at every env step)."""
    off = patch_offsets_m(n, step_m)
    x0, y0 = float(center_xy_m[0]), float(center_xy_m[1])
    out = []
    for raster in rasters:
        patch = np.empty((n, n), dtype=np.float32)
        _gather_patch(np.asarray(raster, dtype=np.float64), float(cell_m), x0, y0, off, float(outside), patch)
        out.append(patch)
    return tuple(out)


@numba.njit(cache=True)
def _gather_patch(
    raster: NDArray[np.float64],
    cell_m: float,
    x0_m: float,
    y0_m: float,
    off_m: FloatArray,
    outside: float,
    out: NDArray[np.float32],
) -> None:
    """``out[i, j]``: the raster cell that ``(x0 + off[i], y0 + off[j])`` falls in, ``outside``
    beyond the raster; the area's far edge belongs to its last cell (City.cell_of)."""
    nx, ny = raster.shape
    n = off_m.shape[0]
    fy = np.empty(n, dtype=np.int64)
    for j in range(n):
        y = y0_m + off_m[j]
        f = math.floor(y / cell_m)
        if f == ny and y <= ny * cell_m:
            f = ny - 1
        fy[j] = f
    for i in range(n):
        x = x0_m + off_m[i]
        fx = math.floor(x / cell_m)
        if fx == nx and x <= nx * cell_m:
            fx = nx - 1
        for j in range(n):
            if 0 <= fx < nx and 0 <= fy[j] < ny:
                out[i, j] = raster[fx, fy[j]]
            else:
                out[i, j] = outside


def egocentric_patch(
    raster: NDArray[np.floating],
    cell_m: float,
    center_xy_m: FloatArray,
    n: int,
    step_m: float,
    outside: float,
) -> NDArray[np.float32]:
    """The (n, n) float32 patch of ``raster`` (nx, ny; cells of ``cell_m``) around ``center_xy_m``."""
    return egocentric_patches((raster,), cell_m, center_xy_m, n, step_m, outside)[0]


def lattice_center_m(xy_m: FloatArray, step_m: float) -> FloatArray:
    """The centre of the lattice cell of pitch ``step_m`` that holds ``xy_m`` (2,): a coarse patch
    centred there changes only when the UAV crosses into the next lattice cell."""
    return (np.floor(np.asarray(xy_m, dtype=np.float64) / step_m) + 0.5) * step_m
