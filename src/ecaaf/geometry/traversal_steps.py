"""Per-step pieces of the cell traversal of :mod:`ecaaf.geometry.traversal` (split for size).

Roof look-ups with the edge/corner rule, exact heights along the segment, the clearance
contributions and their division-free pre-test, and the block-jump helpers. See
:mod:`ecaaf.geometry.traversal` for the exactness argument; nothing here uses ``fastmath``.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

LOS = 0
ASSUMED_LOS = 1
NLOS = 2

_MODE_SEGMENT = 0
_MODE_CLEARANCE = 1

#: Cells per side of the blocks whose bound maxima let the traversal jump (0 = off).
BLOCK_CELLS = 16
#: Cells per side of the finer blocks tried inside a coarse block that cannot be jumped (0 = off).
#: Off by default: 4 and 8 were measured no faster for segments and 15-20 % slower for the grid
#: on the default city (the extra block tests cost more than the cells they skip).
FINE_CELLS = 0


@numba.njit(cache=True, inline="always", error_model="numpy")
def _h(H: NDArray[np.float64], i: int, j: int) -> float:
    """Roof height of cell (i, j); bare ground outside the raster."""
    if i < 0 or j < 0 or i >= H.shape[0] or j >= H.shape[1]:
        return 0.0
    return H[i, j]


@numba.njit(cache=True, inline="always", error_model="numpy")
def _h_low(H: NDArray[np.float64], i: int, j: int, wx: int, wy: int) -> float:
    """Lowest roof of cells i-wx..i x j-wy..j (wx/wy = 1 when the point lies on a grid line)."""
    h = _h(H, i, j)
    if wx:
        h = min(h, _h(H, i - 1, j))
    if wy:
        h = min(h, _h(H, i, j - 1))
    if wx and wy:
        h = min(h, _h(H, i - 1, j - 1))
    return h


@numba.njit(cache=True, inline="always", error_model="numpy")
def _z_at(z0: float, z1: float, t: float) -> float:
    """Height at parameter t, exact at both ends and for level segments (ties stay ties)."""
    if t <= 0.5:
        return z0 + t * (z1 - z0)
    return z1 - (1.0 - t) * (z1 - z0)


@numba.njit(cache=True, inline="always", error_model="numpy")
def _clear_above(h: float, z0: float, ta: float, tb: float) -> float:
    """Lowest far-end altitude z keeping z(t) = z0 + t (z - z0) >= h at t = ta and t = tb.

    For h > z0 the entry point binds (z0 + (h - z0)/ta; +inf when ta = 0, i.e. the near end
    is inside the box); for h <= z0 the exit point binds (z0 + (h - z0)/tb).
    """
    if h > z0:
        if ta <= 0.0:
            return math.inf
        return z0 + (h - z0) / ta
    return z0 + (h - z0) / tb


@numba.njit(cache=True, inline="always", error_model="numpy")
def _may_raise(h: float, z0: float, ta: float, tb: float, z_cur: float) -> bool:
    """Could :func:`_clear_above` exceed z_cur? Division-free: c > z_cur <=> (h - z0) > (z_cur - z0) t.

    The slack (1e-9 relative, far above rounding) only lets through contributions that then
    lose the max, so the running maximum is bit-identical to evaluating every cell.
    """
    t = ta if h > z0 else tb
    if h > z0 and ta <= 0.0:
        return True
    lhs = h - z0
    rhs = (z_cur - z0) * t
    return lhs - rhs > -1e-9 * (1.0 + abs(lhs) + abs(rhs))


@numba.njit(cache=True, inline="always", error_model="numpy")
def _first_after(o: float, d: float, c: float, s: int, guess: int, t: float) -> int:
    """First cell index k (walking in direction s from ``guess``) whose exit boundary is after t."""
    k = guess
    while (((k + 1) if s > 0 else k) * c - o) / d <= t:
        k += s
    while (((k - s + 1) if s > 0 else k - s) * c - o) / d > t:
        k -= s
    return k


@numba.njit(cache=True, inline="always", error_model="numpy")
def _block_exit(
    bi: int,
    bj: int,
    bsz: int,
    sx: int,
    sy: int,
    x0: float,
    y0: float,
    dx: float,
    dy: float,
    c: float,
    t1: float,
) -> float:
    """Segment parameter where it leaves block (bi, bj) of ``bsz`` cells (at most t1)."""
    tbx = math.inf
    tby = math.inf
    if sx != 0:
        tbx = (((bi + 1) * bsz if sx > 0 else bi * bsz) * c - x0) / dx
    if sy != 0:
        tby = (((bj + 1) * bsz if sy > 0 else bj * bsz) * c - y0) / dy
    return min(tbx, tby, t1)


@numba.njit(cache=True, inline="always", error_model="numpy")
def _skip_block(
    mode: int, hl: float, hu: float, z0: float, za: float, zb_: float, ta: float, tb_: float,
    assumed: bool, zl: float, zu: float,
) -> bool:  # fmt: skip
    """Can no cell of a block with bound maxima (hl, hu), crossed on (ta, tb_), change the result?

    Segment mode: its lowest segment point (less a margin far above float rounding) clears the
    block's highest possible roof. Clearance mode: no cell can raise either running maximum.
    """
    if mode == _MODE_SEGMENT:
        zmin = min(za, zb_) - 1e-9 * (1.0 + abs(za) + abs(zb_))
        return zmin > hu or (assumed and zmin > hl)
    return not _may_raise(hl, z0, ta, tb_, zl) and not _may_raise(hu, z0, ta, tb_, zu)


@numba.njit(cache=True, inline="always", error_model="numpy")
def _jump(
    x0: float, y0: float, dx: float, dy: float, c: float, sx: int, sy: int, nx: int, ny: int,
    i: int, j: int, tx: float, ty: float, tb_: float,
) -> tuple[int, int, float, float, bool]:  # fmt: skip
    """Traversal state after stepping over every cell boundary at or before tb_; True = left the raster."""
    if sx != 0:
        i = _first_after(x0, dx, c, sx, math.floor((x0 + tb_ * dx) / c) - sx, tb_)
        if i < 0 or i >= nx:
            return i, j, tx, ty, True
        tx = (((i + 1) if sx > 0 else i) * c - x0) / dx
    if sy != 0:
        j = _first_after(y0, dy, c, sy, math.floor((y0 + tb_ * dy) / c) - sy, tb_)
        if j < 0 or j >= ny:
            return i, j, tx, ty, True
        ty = (((j + 1) if sy > 0 else j) * c - y0) / dy
    return i, j, tx, ty, False


#: Free-square jumps: a cell at chessboard distance d from the nearest cell with a possible roof
#: (``upper > 0``) is the centre of a (2d - 1)-cell square of bare ground, which no segment at or
#: above the ground can be blocked by and no clearance can be raised by (with a floor >= 0). The
#: traversal jumps over that square when ``d > free_min`` (0 = off), exactly as over a block; the
#: distances come from :mod:`ecaaf.geometry.freedist`. 2 was the fastest on the default city.
FREE_MIN = 2
#: "No free-distance raster": the jumps are off.
NO_FREE = np.zeros((0, 0), dtype=np.uint8)
