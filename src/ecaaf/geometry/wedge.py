"""Which grid columns can see a change: the angular wedge behind changed raster cells.

The LoS state of grid column g (BS ray b -> g in the horizontal plane) depends only on the
cells whose *closed* square that ray touches (the traversal of :mod:`ecaaf.geometry.los` reads
a cell's own height, or its neighbours' when the ray runs along a shared edge). A ray from b
reaches the closed square S only if its azimuth lies in S's angular span seen from b and its
length is at least ``dist(b, S)``. Columns passing both tests (with a 1e-9 pad) are a superset
of those affected; recomputing a superset with the same deterministic kernel gives exactly the
rebuild's result. If b lies in a changed square, every column is affected.

Columns are kept sorted by azimuth, so each changed cell costs a binary search plus the columns
inside its wedge.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

_PAD = 1e-9


class ColumnIndex:
    """Azimuth-sorted grid columns (x_m[i], y_m[j]) around one BS, for wedge look-ups."""

    def __init__(self, bs_xy_m: NDArray[np.float64], x_m: NDArray[np.float64], y_m: NDArray[np.float64]):
        dx = x_m[:, None] - bs_xy_m[0]
        dy = y_m[None, :] - bs_xy_m[1]
        theta = np.arctan2(dy, dx).ravel()
        self.order = np.argsort(theta, kind="stable").astype(np.int64)
        self.theta_sorted = np.ascontiguousarray(theta[self.order])
        self.dist_m = np.ascontiguousarray(np.hypot(dx, dy).ravel())
        self.bs_xy_m = np.asarray(bs_xy_m[:2], dtype=np.float64)

    @property
    def nbytes(self) -> int:
        return int(self.order.nbytes + self.theta_sorted.nbytes + self.dist_m.nbytes)

    def affected(self, cell_m: float, ix: NDArray[np.intp], iy: NDArray[np.intp]) -> NDArray[np.int64]:
        """Flat column indices (i * ny + j) whose BS ray may touch any of the given cells."""
        mark = np.zeros(self.dist_m.size, dtype=np.uint8)
        _mark_wedges(
            float(self.bs_xy_m[0]),
            float(self.bs_xy_m[1]),
            float(cell_m),
            self.theta_sorted,
            self.order,
            self.dist_m,
            np.ascontiguousarray(ix, dtype=np.int64),
            np.ascontiguousarray(iy, dtype=np.int64),
            mark,
        )
        return np.flatnonzero(mark).astype(np.int64)


@numba.njit(cache=True)
def _mark_range(
    lo: float,
    hi: float,
    r_min: float,
    theta: NDArray[np.float64],
    order: NDArray[np.int64],
    dist: NDArray[np.float64],
    mark: NDArray[np.uint8],
) -> None:
    k0 = np.searchsorted(theta, lo, side="left")
    k1 = np.searchsorted(theta, hi, side="right")
    for k in range(k0, k1):
        col = order[k]
        if dist[col] >= r_min:
            mark[col] = 1


@numba.njit(cache=True)
def _mark_wedges(
    bx: float,
    by: float,
    c: float,
    theta: NDArray[np.float64],
    order: NDArray[np.int64],
    dist: NDArray[np.float64],
    ix: NDArray[np.int64],
    iy: NDArray[np.int64],
    mark: NDArray[np.uint8],
) -> None:
    for n in range(ix.shape[0]):
        x0 = ix[n] * c
        y0 = iy[n] * c
        x1 = x0 + c
        y1 = y0 + c
        if x0 - _PAD <= bx <= x1 + _PAD and y0 - _PAD <= by <= y1 + _PAD:
            mark[:] = 1  # the BS touches a changed cell: every ray starts there
            return
        tc = math.atan2(0.5 * (y0 + y1) - by, 0.5 * (x0 + x1) - bx)
        lo = math.inf
        hi = -math.inf
        for cx, cy in ((x0, y0), (x1, y0), (x0, y1), (x1, y1)):
            a = math.atan2(cy - by, cx - bx) - tc
            if a > math.pi:
                a -= 2 * math.pi
            elif a <= -math.pi:
                a += 2 * math.pi
            lo = min(lo, a)
            hi = max(hi, a)
        lo = tc + lo - _PAD
        hi = tc + hi + _PAD
        r_min = math.hypot(min(max(bx, x0), x1) - bx, min(max(by, y0), y1) - by) - _PAD
        if lo < -math.pi:
            _mark_range(lo + 2 * math.pi, math.pi, r_min, theta, order, dist, mark)
            _mark_range(-math.pi, hi, r_min, theta, order, dist, mark)
        elif hi > math.pi:
            _mark_range(lo, math.pi, r_min, theta, order, dist, mark)
            _mark_range(-math.pi, hi - 2 * math.pi, r_min, theta, order, dist, mark)
        else:
            _mark_range(lo, hi, r_min, theta, order, dist, mark)
