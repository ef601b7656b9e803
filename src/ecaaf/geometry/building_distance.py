"""Exact Euclidean distance from points to the buildings of a height raster.

A cell ``(ix, iy)`` with roof height ``h > 0`` is the box ``[ix c, (ix+1) c] x [iy c, (iy+1) c]
x [0, h]`` (``c`` = ``cell_m``; the raster convention of :mod:`ecaaf.world.city`); ground
(``h = 0``) is no building. The distance of a point to one box is the norm of its per-axis
excess over the box's extent, and to the city the minimum over its buildings; a point inside
a building (``z <= h`` above its cell, :meth:`City.is_free` false) is at distance 0.

The search runs over square rings of cells around the point's cell, outwards: every cell of
ring ``r >= 1`` lies at least ``(r - 1) c`` away horizontally, so the search stops at the first
ring that cannot beat the best distance found. Compiled; the result equals the minimum over
every building cell (a test compares the two).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from ecaaf.errors import InputError


@numba.njit(cache=True, inline="always")
def _box_distance(px: float, py: float, pz: float, x0: float, y0: float, c: float, h: float) -> float:
    dx = max(x0 - px, 0.0, px - (x0 + c))
    dy = max(y0 - py, 0.0, py - (y0 + c))
    dz = max(pz - h, 0.0)  # the point is above ground: only the roof can be above it
    return math.sqrt(dx * dx + dy * dy + dz * dz)


@numba.njit(cache=True, inline="always")
def _closer(
    heights: NDArray[np.float64], i: int, j: int, c: float, px: float, py: float, pz: float, best: float
) -> float:
    h = heights[i, j]
    if h > 0.0:
        return min(best, _box_distance(px, py, pz, i * c, j * c, c, h))
    return best


@numba.njit(cache=True)
def _distances(
    heights: NDArray[np.float64], c: float, pts: NDArray[np.float64], out: NDArray[np.float64]
) -> None:
    nx, ny = heights.shape
    for k in range(pts.shape[0]):
        px, py, pz = pts[k, 0], pts[k, 1], pts[k, 2]
        i0 = int(px // c)
        j0 = int(py // c)
        best = math.inf
        r = 0
        while r == 0 or (r - 1) * c < best:
            lo_i, hi_i, lo_j, hi_j = i0 - r, i0 + r, j0 - r, j0 + r
            if lo_i < 0 and lo_j < 0 and hi_i >= nx and hi_j >= ny:
                break  # this ring and every later one lie wholly outside the raster
            for i in range(max(lo_i, 0), min(hi_i, nx - 1) + 1):
                if i == lo_i or i == hi_i:  # the ring's first and last rows: all of their cells
                    js = range(max(lo_j, 0), min(hi_j, ny - 1) + 1)
                    for j in js:
                        best = _closer(heights, i, j, c, px, py, pz, best)
                else:  # the rows between: the ring's two ends
                    if 0 <= lo_j < ny:
                        best = _closer(heights, i, lo_j, c, px, py, pz, best)
                    if 0 <= hi_j < ny:
                        best = _closer(heights, i, hi_j, c, px, py, pz, best)
            r += 1
        out[k] = best


def building_distance_m(
    heights_m: NDArray[np.float64], cell_m: float, points_m: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Distance of each point ``(..., 3)`` to the nearest building of ``heights_m``, m (module doc);
    +inf with no building at all, 0 inside one."""
    h = np.ascontiguousarray(heights_m, dtype=np.float64)
    p = np.asarray(points_m, dtype=np.float64)
    if h.ndim != 2 or p.shape[-1:] != (3,):
        raise InputError("building_distance_m needs a 2-D height raster and points of shape (..., 3)")
    if not (math.isfinite(cell_m) and cell_m > 0):
        raise InputError(f"cell_m must be a positive number (got {cell_m})")
    flat = np.ascontiguousarray(p.reshape(-1, 3))
    if not np.all(np.isfinite(flat)):
        raise InputError("points contain NaN or infinity")
    out = np.empty(flat.shape[0], dtype=np.float64)
    _distances(h, float(cell_m), flat, out)
    return out.reshape(p.shape[:-1])
