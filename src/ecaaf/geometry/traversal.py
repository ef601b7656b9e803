"""The compiled cell traversal behind :mod:`ecaaf.geometry.los` and :mod:`ecaaf.geometry.clearance`.

The blocking (tie) rule is stated in :mod:`ecaaf.geometry.los`.

**Exact evaluation.** Amanatides–Woo traversal of the cells whose *open* square the segment's
horizontal projection crosses with positive length. On such a crossing ``(t_a, t_b)`` of the
segment parameter, the segment is straight, so it goes below the roof ``h`` somewhere in the
open interval iff ``min(z(t_a), z(t_b)) < h``. Isolated crossing points (edges and corners hit
transversally) never add blocking, since their ``H_low`` is at most the roofs on either side;
they are skipped (a diagonal through a corner steps both indices at once). Segments whose
projection runs along a grid line (or is a single point) use ``H_low`` of the neighbour pair
(or of the up-to-four cells around the point). Ties are decided on the float64 values: a
crossing parameter or height that is equal in float64 is a tie. Crossing parameters are
``(boundary - x0) / dx``, correctly rounded, so inputs on a fine lattice (e.g. multiples of
1/4 m) give exact ties. Kernels use numba's ``error_model="numpy"`` (no zero-division checks;
no division by zero reaches a used value) and never ``fastmath``, which would break ties.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from ecaaf.geometry.traversal_steps import (  # noqa: F401  (re-exported)
    _MODE_CLEARANCE,
    _MODE_SEGMENT,
    ASSUMED_LOS,
    BLOCK_CELLS,
    FINE_CELLS,
    LOS,
    NLOS,
    _block_exit,
    _clear_above,
    _first_after,
    _h,
    _h_low,
    _jump,
    _may_raise,
    _skip_block,
    _z_at,
)


@numba.njit(cache=True, error_model="numpy")
def _scan(
    lower: NDArray[np.float64],
    upper: NDArray[np.float64],
    c: float,
    x0: float,
    y0: float,
    z0: float,
    x1: float,
    y1: float,
    z1: float,
    mode: int,
    z_floor: float,
    z_ceil: float,
    bmax_l: NDArray[np.float64],
    bmax_u: NDArray[np.float64],
    bsz: int,
    fmax_l: NDArray[np.float64],
    fmax_u: NDArray[np.float64],
    fsz: int,
    free: NDArray[np.uint8],
    free_min: int,
) -> tuple[int, float, float]:
    """Traverse the cells under segment p0 -> p1.

    ``bmax_l``/``bmax_u`` are the bounds' maxima over blocks of ``bsz`` x ``bsz`` cells
    (:func:`block_maxima`; ``bsz = 0`` disables them), ``fmax_*`` those over finer blocks of
    ``fsz`` cells, tried inside a coarse block that cannot be jumped (``fsz = 0``: off). A block whose maxima
    provably cannot change the result (a margin of ~1e-9 relative keeps float rounding on the
    safe side) is jumped over: the traversal state after the jump — every cell boundary at or before the
    block exit stepped over — is the state the cell-by-cell traversal would reach, so the
    result is identical, only faster. ``free`` (:func:`free_distance` of ``upper``; ``NO_FREE``
    or ``free_min = 0``: off) adds the bare-ground square centred on the current cell, tried
    where the blocks cannot be jumped: along a street the blocks hold roofs, the square does not.

    Segment mode: returns (state, nan, nan). Clearance mode (p0 = BS, z1 unused): returns
    (0, z_lower, z_upper), the minimum far-end altitudes clear of ``lower`` / ``upper``,
    clamped below at z_floor (pass -inf for exact values). The scan stops once z_lower exceeds
    z_ceil: z_lower is then +inf, z_upper the running maximum so far (a lower bound) and the
    first value the flat index ``i * ny + j`` of the cell that stopped it (a hint for
    neighbouring columns, see :func:`ecaaf.geometry.clearance.blocked_by`).
    """
    nx, ny = lower.shape
    dx = x1 - x0
    dy = y1 - y0
    t0 = 0.0
    t1 = 1.0
    # Clip to the raster: outside it there is only ground, which blocks nothing (z >= 0).
    if dx == 0.0:
        if x0 < 0.0 or x0 > nx * c:
            t1 = -1.0
    else:
        ta = (0.0 - x0) / dx
        tb = (nx * c - x0) / dx
        t0 = max(t0, min(ta, tb))
        t1 = min(t1, max(ta, tb))
    if dy == 0.0:
        if y0 < 0.0 or y0 > ny * c:
            t1 = -1.0
    else:
        ta = (0.0 - y0) / dy
        tb = (ny * c - y0) / dy
        t0 = max(t0, min(ta, tb))
        t1 = min(t1, max(ta, tb))
    # Running maxima start at the floor: contributions below it are not needed (the caller
    # reports such values as -inf), and ground cells then never cost a division or stop a jump.
    zl = z_floor
    zu = z_floor
    if t0 > t1:
        return LOS, zl, zu

    xs = x0 + t0 * dx
    ys = y0 + t0 * dy
    wx = 0
    wy = 0
    if dx > 0.0:
        i = min(max(math.floor(xs / c), 0), nx - 1)
        sx = 1
    elif dx < 0.0:
        i = min(max(math.ceil(xs / c) - 1, 0), nx - 1)
        sx = -1
    else:
        f = xs / c
        i = math.floor(f)
        wx = 1 if i == f else 0  # on a grid line: both neighbour columns count
        sx = 0
    if dy > 0.0:
        j = min(max(math.floor(ys / c), 0), ny - 1)
        sy = 1
    elif dy < 0.0:
        j = min(max(math.ceil(ys / c) - 1, 0), ny - 1)
        sy = -1
    else:
        f = ys / c
        j = math.floor(f)
        wy = 1 if j == f else 0
        sy = 0

    assumed = False
    if sx == 0 and sy == 0:  # vertical segment (or a point): one closure neighbourhood
        hl = _h_low(lower, i, j, wx, wy)
        hu = _h_low(upper, i, j, wx, wy)
        if mode == _MODE_SEGMENT:
            zm = min(z0, z1)
            if zm < hl:
                return NLOS, math.nan, math.nan
            return (ASSUMED_LOS if zm < hu else LOS), math.nan, math.nan
        return 0, _clear_above(hl, z0, 0.0, 1.0), _clear_above(hu, z0, 0.0, 1.0)

    tx = math.inf
    ty = math.inf
    if sx > 0:
        tx = ((i + 1) * c - x0) / dx
    elif sx < 0:
        tx = (i * c - x0) / dx
    if sy > 0:
        ty = ((j + 1) * c - y0) / dy
    elif sy < 0:
        ty = (j * c - y0) / dy
    # The boundary after the next one, computed one step ahead (same expression from the index,
    # so bit-identical) to keep the division off the step's dependency chain; unused (inf/nan)
    # on a fixed axis.
    txn = (((i + sx + 1) if sx > 0 else i + sx) * c - x0) / dx
    tyn = (((j + sy + 1) if sy > 0 else j + sy) * c - y0) / dy

    edge = wx != 0 or wy != 0  # running along a grid line: read the neighbour pair
    use_blocks = bsz > 0 and not edge
    use_fine = use_blocks and fsz > 0
    use_free = free_min > 0 and free.shape[0] == nx and free.shape[1] == ny and not edge
    pbi = -1
    pbj = -1
    pfi = -1
    pfj = -1
    ta = t0
    za = _z_at(z0, z1, ta)
    while True:
        if use_blocks or use_free:
            skip = False
            tb_ = 0.0
            zb_ = 0.0
            if use_blocks and (i // bsz != pbi or j // bsz != pbj):
                pbi = i // bsz
                pbj = j // bsz
                tb_ = _block_exit(pbi, pbj, bsz, sx, sy, x0, y0, dx, dy, c, t1)
                zb_ = _z_at(z0, z1, tb_)
                skip = _skip_block(
                    mode, bmax_l[pbi, pbj], bmax_u[pbi, pbj], z0, za, zb_, ta, tb_, assumed, zl, zu
                )
            if not skip and use_fine and (i // fsz != pfi or j // fsz != pfj):
                pfi = i // fsz
                pfj = j // fsz
                tb_ = _block_exit(pfi, pfj, fsz, sx, sy, x0, y0, dx, dy, c, t1)
                zb_ = _z_at(z0, z1, tb_)
                skip = _skip_block(
                    mode, fmax_l[pfi, pfj], fmax_u[pfi, pfj], z0, za, zb_, ta, tb_, assumed, zl, zu
                )
            if not skip and use_free and free[i, j] > free_min:
                # The square of half-width d - 1 round cell (i, j) is bare ground; its exit is a
                # cell boundary, computed as the traversal computes it (same bits).
                r = np.int64(free[i, j]) - 1
                tqx = math.inf
                tqy = math.inf
                if sx != 0:
                    tqx = (((i + r + 1) if sx > 0 else i - r) * c - x0) / dx
                if sy != 0:
                    tqy = (((j + r + 1) if sy > 0 else j - r) * c - y0) / dy
                tb_ = min(tqx, tqy, t1)
                zb_ = _z_at(z0, z1, tb_)
                skip = _skip_block(mode, 0.0, 0.0, z0, za, zb_, ta, tb_, assumed, zl, zu)
            if skip:
                if tb_ >= t1:
                    break
                i, j, tx, ty, out = _jump(x0, y0, dx, dy, c, sx, sy, nx, ny, i, j, tx, ty, tb_)
                if out:
                    break
                txn = (((i + sx + 1) if sx > 0 else i + sx) * c - x0) / dx
                tyn = (((j + sy + 1) if sy > 0 else j + sy) * c - y0) / dy
                ta = tb_
                za = zb_
                continue
        tn = tx if tx < ty else ty
        last = tn >= t1
        if last:
            tn = t1
        if tn > ta:  # a crossing of positive length through the open cell (or along an edge)
            if edge:
                hl = _h_low(lower, i, j, wx, wy)
                hu = _h_low(upper, i, j, wx, wy)
            else:  # i, j are inside the raster here (clipped, checked on every step)
                hl = lower[i, j]
                hu = upper[i, j]
            if mode == _MODE_SEGMENT:
                zb = _z_at(z0, z1, tn)
                zm = za if za < zb else zb
                za = zb
                if zm < hl:
                    return NLOS, math.nan, math.nan
                if zm < hu:
                    assumed = True
            else:
                if _may_raise(hl, z0, ta, tn, zl):
                    zl = max(zl, _clear_above(hl, z0, ta, tn))
                    if zl > z_ceil:
                        return i * ny + j, math.inf, zu  # the stopping cell; zu: a lower bound
                if _may_raise(hu, z0, ta, tn, zu):
                    zu = max(zu, _clear_above(hu, z0, ta, tn))
        if last:
            break
        # Step every axis whose boundary is at tn (both at an exact corner: the diagonal cell is
        # only touched). Branch-free, since the x/y choice is unpredictable; boundaries are
        # recomputed from the index (no accumulated drift), so exact ties stay exact.
        stx = tx <= ty
        sty = ty <= tx
        i += sx * stx
        j += sy * sty
        if (stx and (i < 0 or i >= nx)) or (sty and (j < 0 or j >= ny)):
            break
        ntx = (((i + sx + 1) if sx > 0 else i + sx) * c - x0) / dx  # unused (inf/nan) on a fixed axis
        nty = (((j + sy + 1) if sy > 0 else j + sy) * c - y0) / dy
        tx = txn if stx else tx
        ty = tyn if sty else ty
        txn = ntx if stx else txn
        tyn = nty if sty else tyn
        ta = tn
    if mode == _MODE_SEGMENT:
        return (ASSUMED_LOS if assumed else LOS), math.nan, math.nan
    return 0, zl, zu


@numba.njit(cache=True, parallel=True, error_model="numpy")
def _segment_states_kernel(
    lower: NDArray[np.float64],
    upper: NDArray[np.float64],
    c: float,
    p0: NDArray[np.float64],
    p1: NDArray[np.float64],
    out: NDArray[np.int8],
    bmax_l: NDArray[np.float64],
    bmax_u: NDArray[np.float64],
    bsz: int,
    fmax_l: NDArray[np.float64],
    fmax_u: NDArray[np.float64],
    fsz: int,
    free: NDArray[np.uint8],
    free_min: int,
) -> None:
    for k in numba.prange(p0.shape[0]):
        s, _a, _b = _scan(
            lower,
            upper,
            c,
            p0[k, 0],
            p0[k, 1],
            p0[k, 2],
            p1[k, 0],
            p1[k, 1],
            p1[k, 2],
            _MODE_SEGMENT,
            0.0,
            0.0,
            bmax_l,
            bmax_u,
            bsz,
            fmax_l,
            fmax_u,
            fsz,
            free,
            free_min,
        )
        out[k] = s


@numba.njit(cache=True, error_model="numpy")
def _segment_states_serial(
    lower: NDArray[np.float64],
    upper: NDArray[np.float64],
    c: float,
    p0: NDArray[np.float64],
    p1: NDArray[np.float64],
    out: NDArray[np.int8],
    bmax_l: NDArray[np.float64],
    bmax_u: NDArray[np.float64],
    bsz: int,
    fmax_l: NDArray[np.float64],
    fmax_u: NDArray[np.float64],
    fsz: int,
    free: NDArray[np.uint8],
    free_min: int,
) -> None:
    """:func:`_segment_states_kernel` on the calling thread (same ``_scan``, same results): for a
    few segments, waking numba's thread pool costs more than the traversal."""
    for k in range(p0.shape[0]):
        s, _a, _b = _scan(
            lower, upper, c, p0[k, 0], p0[k, 1], p0[k, 2], p1[k, 0], p1[k, 1], p1[k, 2],
            _MODE_SEGMENT, 0.0, 0.0, bmax_l, bmax_u, bsz, fmax_l, fmax_u, fsz, free, free_min,
        )  # fmt: skip
        out[k] = s
