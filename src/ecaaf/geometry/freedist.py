"""Chessboard free distances: how far each raster cell is from the nearest possible roof.

``free[i, j] = min(cap, max(|i - i'|, |j - j'|))`` over the cells ``(i', j')`` with ``upper > 0``
(0 on such cells, ``cap`` when none is that close; cells beyond the raster are bare ground). The
cell traversal (:mod:`ecaaf.geometry.traversal`) jumps over the bare-ground square of half-width
``free - 1`` round its current cell: along a street its 16-cell blocks always hold a roof, the
square does not. Any raster that never *over*-states a distance keeps the jumps exact, so a map
whose cells only lose possible roofs (unknown space seen to be street) may refresh late.
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

#: Distances are stored as uint8, capped here: a jump of 16 cells spans a street; a larger cap
#: widens every refresh window (2 x cap per side) for squares that rarely occur.
FREE_CAP = 16
#: Cells that lost their possible roof are taken into the distances in batches of this many.
FREE_BATCH = 4096

__all__ = ["FREE_BATCH", "FREE_CAP", "FreeDistance", "free_distance", "refresh_free_distance"]


@numba.njit(cache=True)
def _chessboard(
    upper: NDArray[np.float64], i0: int, i1: int, j0: int, j1: int, cap: int
) -> NDArray[np.uint8]:
    """Chessboard distance, capped, from each cell of ``upper[i0:i1, j0:j1]`` to the nearest cell
    of that window with ``upper > 0`` (or NaN); cells beyond the window count as bare ground.
    Two raster passes with the unit 3 x 3 mask (Rosenfeld & Pfaltz 1966: exact for this metric),
    on a copy padded by one cell of ``cap`` (no bounds tests in the passes). Returns the padded
    array; the window's cells are ``[1:-1, 1:-1]``."""
    n, m = i1 - i0, j1 - j0
    d = np.full((n + 2, m + 2), cap, dtype=np.uint8)
    for a in range(n):
        for b in range(m):
            h = upper[i0 + a, j0 + b]
            if h > 0.0 or h != h:
                d[a + 1, b + 1] = 0
    # Per row: the previous row's three neighbours (final already; vectorisable), then the
    # left neighbour (a 1-D scan): the raster-order pass's result, cell for cell.
    for a in range(1, n + 1):
        for b in range(1, m + 1):
            v = min(d[a - 1, b - 1], d[a - 1, b], d[a - 1, b + 1]) + 1
            d[a, b] = min(d[a, b], v)
        for b in range(1, m + 1):
            d[a, b] = min(d[a, b], d[a, b - 1] + 1)
    for a in range(n, 0, -1):
        for b in range(1, m + 1):
            v = min(d[a + 1, b - 1], d[a + 1, b], d[a + 1, b + 1]) + 1
            d[a, b] = min(d[a, b], v)
        for b in range(m, 0, -1):
            d[a, b] = min(d[a, b], d[a, b + 1] + 1)
    return d


@numba.njit(cache=True)
def free_distance(upper: NDArray[np.float64], cap: int = FREE_CAP) -> NDArray[np.uint8]:
    """(nx, ny) uint8: chessboard distance to the nearest cell with ``upper > 0``, capped at ``cap``
    (0 on such cells; cells beyond the raster are bare ground); ``cap`` <= 254."""
    nx, ny = upper.shape
    return _chessboard(upper, 0, nx, 0, ny, cap)[1:-1, 1:-1].copy()


@numba.njit(cache=True)
def refresh_free_distance(
    upper: NDArray[np.float64],
    free: NDArray[np.uint8],
    ix: NDArray[np.int64],
    iy: NDArray[np.int64],
    cap: int,
) -> None:
    """Update ``free`` (:func:`free_distance` of the raster before) after cells (ix, iy) of ``upper``
    changed: a change moves capped distances within ``cap`` cells of it only, so the changed cells'
    bounding box grown by ``cap`` is recomputed, from the box grown by ``cap`` again (every roof within
    ``cap`` of a recomputed cell lies inside it), giving exactly :func:`free_distance` of ``upper``."""
    if ix.shape[0] == 0:
        return
    nx, ny = upper.shape
    a0, a1, b0, b1 = ix.min(), ix.max() + 1, iy.min(), iy.max() + 1
    r0, r1, s0, s1 = max(a0 - cap, 0), min(a1 + cap, nx), max(b0 - cap, 0), min(b1 + cap, ny)
    w0, w1, v0, v1 = max(r0 - cap, 0), min(r1 + cap, nx), max(s0 - cap, 0), min(s1 + cap, ny)
    d = _chessboard(upper, w0, w1, v0, v1, cap)
    for i in range(r0, r1):
        for j in range(s0, s1):
            free[i, j] = d[i - w0 + 1, j - v0 + 1]


class FreeDistance:
    """A map's free distances, kept valid (never over-stated) as its upper bounds change."""

    def __init__(self, upper: NDArray[np.float64], cap: int = FREE_CAP, batch: int = FREE_BATCH) -> None:
        self.cap, self.batch = int(cap), int(batch)
        self.array = free_distance(upper, self.cap)
        self._pending: list[tuple[NDArray[np.int64], NDArray[np.int64]]] = []

    def update(
        self,
        upper: NDArray[np.float64],
        ix: NDArray[np.int64],
        iy: NDArray[np.int64],
        old: NDArray[np.float64],
    ) -> None:
        """Cells (ix, iy) of ``upper`` changed from ``old``: a cell that gained a possible roof
        shrinks distances now; cells that lost theirs are refreshed in batches (until then their
        neighbours' distances are merely under-stated)."""
        new = upper[ix, iy]
        roofed = ~(old > 0) & ~(new <= 0)  # NaN counts as a roof, as in free_distance
        if roofed.any():
            refresh_free_distance(upper, self.array, ix[roofed], iy[roofed], self.cap)
        cleared = (old > 0) & (new <= 0)
        if cleared.any():
            self._pending.append((ix[cleared], iy[cleared]))
            if sum(p[0].size for p in self._pending) >= self.batch:
                self.sync(upper)

    def sync(self, upper: NDArray[np.float64]) -> None:
        """Take the pending cells in: the array equals :func:`free_distance` of ``upper`` again."""
        if self._pending:
            px = np.concatenate([p[0] for p in self._pending])
            py = np.concatenate([p[1] for p in self._pending])
            refresh_free_distance(upper, self.array, px, py, self.cap)
            self._pending = []
