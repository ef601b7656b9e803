"""Compiled kernels of the probabilistic radio map: P(LoS) of a BS column, trilinear queries.

**Traversal.** The cells under the segment BS -> (x, y, z_k) and their crossing parameters
``(t_a, t_b)`` are those of :func:`ecaaf.geometry.traversal.scan` (same clipping, start cell,
boundary expressions and edge/corner rule; no block jumps), and the segment's height at a
crossing is :func:`~ecaaf.geometry.traversal.z_at`, so the crossing height
``m = min(z(t_a), z(t_b))`` is bit-identical to the exact segment test: with every cell known
the probability is exactly 1 where that test says clear and 0 where it says blocked.

**One crossing** of a cell with proven bounds ``[l, u]`` at height m (blocked iff the effective
height exceeds m, the tie rule of :mod:`ecaaf.geometry.los`): ``m < l`` blocks surely; ``m >= u``
is surely clear; otherwise (uncertain) it blocks iff the model's height exceeds m -- under the
lots layout the lot's height ``H_g > m`` (a street cell has model height 0, so it is never
uncertain: it blocks iff ``m < l``), under the Poisson layout a hazard
``lambda * length * P(H > m | l <= H <= u)``. A crossing along a grid line or through a corner
reads the neighbouring cells and blocks iff all of them block: any surely clear cell clears it,
all surely blocking block it, else the first uncertain cell's condition is used (its block
probability bounds theirs jointly from above, so P(LoS) is never overstated there).

**One column**, per layer k: ``P_k = 0`` if a crossing surely blocks, else
``exp(-sum hazard) * prod_g P(H_g <= t_gk | L_g <= H_g <= U_g)`` with ``t_gk`` the lowest
uncertain crossing height in lot g (the lot clears the ray iff its height is at most every such
height). Lots are looked up in a per-column list, so a lot whose cells the ray enters twice
(non-convex footprints) still counts once.

**Fast paths** (the result is the same): a cell that cannot stand above the ground (proven bare,
or a street of the lots layout without proven matter) is skipped, segment heights being >= 0; a
cell surely clear at the lowest layer is clear at all of them (the crossing height grows with the
layer); every segment height lies between the BS's and the layer's, so a cell whose bounds hold
that whole range is uncertain at every layer without a height computed; a lot cell uncertain at every layer only widens the lot's span of crossing parameters,
and the lot's threshold at layer k is read once at the end as the segment's height at the span's
start (rising segment) or end (falling one) -- where the segment's height is monotone along it,
the lowest of its crossing heights. (Float rounding of that height can break a tie that the
per-crossing minimum would keep, at one ulp: a ray grazing, exactly, the roof height of a lot
fixed by evidence on its other cells.)
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np
from numpy.typing import NDArray

from ecaaf.geometry.clearance import CHUNK_COLUMNS, mix_stride
from ecaaf.geometry.traversal import z_at
from ecaaf.mapping.plosmap.prior import NO_LOT, conditional_cdf

#: Layout codes of the kernels.
LAYOUT_LOTS = 0
LAYOUT_POISSON = 1

#: Per-cell crossing classes.
_CLEAR = 0
_BLOCK = 1
_UNSURE = 2

#: Cells per side of the blocks the traversal jumps over (0 = off). Streets are 5-17 m wide and
#: lots 13-41 m in the ITU-R P.1410 cities here: 8 cells fit inside both.
JUMP_CELLS = 8
#: Block lot code: cells of several lots (or lots and streets); never jumped.
MIXED = -2


class PlosInputs(NamedTuple):
    """What every ray reads, one kernel argument: the bounds, the prior, the jump blocks.

    ``lots``: lot per cell (``NO_LOT``: none); ``lot_lo``/``lot_hi``: each lot's conditioning
    interval; ``layout``: ``LAYOUT_LOTS`` / ``LAYOUT_POISSON``; ``rate_per_m``: the Poisson
    crossing rate; ``gamma``/``h_min``/``h_max``: the height law. Blocks of ``bsz`` cells
    (:func:`refresh_blocks`; ``bsz = 0``: no jumps): ``blk_lot`` the one lot (or ``NO_LOT``) all
    cells share, else ``MIXED``; ``blk_lo_max``, ``blk_up_min``, ``blk_up_max`` the bounds' extremes.
    """

    lower: NDArray[np.float64]
    upper: NDArray[np.float64]
    c: float
    lots: NDArray[np.int32]
    lot_lo: NDArray[np.float64]
    lot_hi: NDArray[np.float64]
    layout: int
    rate_per_m: float
    gamma: float
    h_min: float
    h_max: float
    bsz: int
    blk_lot: NDArray[np.int32]
    blk_lo_max: NDArray[np.float64]
    blk_up_min: NDArray[np.float64]
    blk_up_max: NDArray[np.float64]


@numba.njit(cache=True)
def refresh_blocks(
    lower: NDArray[np.float64],
    upper: NDArray[np.float64],
    lots: NDArray[np.int32],
    bsz: int,
    bi: NDArray[np.int64],
    bj: NDArray[np.int64],
    blk_lot: NDArray[np.int32],
    blk_lo_max: NDArray[np.float64],
    blk_up_min: NDArray[np.float64],
    blk_up_max: NDArray[np.float64],
) -> None:
    """Recompute the summaries of blocks (bi[n], bj[n]) from their cells (edge blocks: theirs only)."""
    nx, ny = lower.shape
    for n in range(bi.shape[0]):
        a = bi[n]
        b = bj[n]
        g = lots[a * bsz, b * bsz]
        lo = 0.0
        umin = math.inf
        umax = 0.0
        for i in range(a * bsz, min((a + 1) * bsz, nx)):
            for j in range(b * bsz, min((b + 1) * bsz, ny)):
                if lots[i, j] != g:
                    g = MIXED
                lo = max(lo, lower[i, j])
                umin = min(umin, upper[i, j])
                umax = max(umax, upper[i, j])
        blk_lot[a, b] = g
        blk_lo_max[a, b] = lo
        blk_up_min[a, b] = umin
        blk_up_max[a, b] = umax


@numba.njit(cache=True, inline="always", error_model="numpy")
def _first_after(o: float, d: float, c: float, s: int, guess: int, t: float) -> int:
    """First cell index k (walking in direction s from ``guess``) whose exit boundary is after t
    (the traversal's own rule, :mod:`ecaaf.geometry.traversal`)."""
    k = guess
    while (((k + 1) if s > 0 else k) * c - o) / d <= t:
        k += s
    while (((k - s + 1) if s > 0 else k - s) * c - o) / d > t:
        k -= s
    return k


@numba.njit(cache=True, inline="always")
def _classify(l: float, u: float, g: int, layout: int, m: float) -> int:
    if m < l:
        return _BLOCK
    if m >= u or (layout == LAYOUT_LOTS and g == NO_LOT):
        return _CLEAR
    return _UNSURE


@numba.njit(cache=True, inline="always")
def _slot(
    g: int, vis: NDArray[np.int64], nv: int, thr: NDArray[np.float64], span: NDArray[np.float64]
) -> tuple[int, int]:
    """Slot of lot g in the column's list (appended, with thresholds +inf and an empty span, if
    new); returns (slot, nv)."""
    for s in range(nv - 1, -1, -1):
        if vis[s] == g:
            return s, nv
    vis[nv] = g
    thr[nv, :] = math.inf
    span[nv, 0] = math.inf
    span[nv, 1] = -math.inf
    return nv, nv + 1


@numba.njit(cache=True, inline="always")
def _height(z0: float, z1: float, ta: float, tb: float, vertical: bool) -> float:
    """The segment's lowest height on the crossing (ta, tb): ``min(z(ta), z(tb))`` as the exact
    segment test computes it (``min(z0, z1)`` for a vertical segment)."""
    if vertical:
        return min(z0, z1)
    za = z_at(z0, z1, ta)
    zb = z_at(z0, z1, tb)
    return za if za < zb else zb


@numba.njit(cache=True, error_model="numpy")
def column_probabilities(
    inp: PlosInputs,
    x0: float,
    y0: float,
    z0: float,
    x1: float,
    y1: float,
    gz: NDArray[np.float64],
    out: NDArray[np.float64],
    thr: NDArray[np.float64],
    span: NDArray[np.float64],
    vis: NDArray[np.int64],
    blocked: NDArray[np.bool_],
    hazard: NDArray[np.float64],
) -> None:
    """P(LoS) of the segments (x0, y0, z0) -> (x1, y1, gz[k]) into ``out[k]`` (module docstring);
    ``gz`` ascending.

    ``thr`` (>= nx + ny + 4, nz), ``span`` (same rows, 2), ``vis`` (same rows), ``blocked`` and
    ``hazard`` (nz,): scratch.
    """
    lower = inp.lower
    upper = inp.upper
    c = inp.c
    lots = inp.lots
    layout = inp.layout
    rate_per_m = inp.rate_per_m
    gamma = inp.gamma
    h_min = inp.h_min
    h_max = inp.h_max
    bsz = inp.bsz
    nx, ny = lower.shape
    nz = gz.shape[0]
    for k in range(nz):
        blocked[k] = False
        hazard[k] = 0.0
    nv = 0
    dx = x1 - x0
    dy = y1 - y0
    length = math.hypot(dx, dy)
    t0 = 0.0
    t1 = 1.0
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
    if t0 > t1:
        for k in range(nz):
            out[k] = 1.0
        return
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
        wx = 1 if i == f else 0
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
    edge = wx != 0 or wy != 0
    vertical = sx == 0 and sy == 0
    top = nz - 1
    z_floor = min(z0, gz[0])
    z_ceil = max(z0, gz[top])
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
    use_blocks = bsz > 0 and not edge and not vertical
    pbi = -1
    pbj = -1
    ta = t0
    while True:
        if use_blocks and (i // bsz != pbi or j // bsz != pbj):
            # A block of bare cells, or one lot's cells uncertain at every layer, is crossed in
            # one step: the state after it is the one the cell-by-cell steps reach.
            pbi = i // bsz
            pbj = j // bsz
            bl = inp.blk_lot[pbi, pbj]
            lo_b = inp.blk_lo_max[pbi, pbj]
            bare = inp.blk_up_max[pbi, pbj] <= 0.0 or (layout == LAYOUT_LOTS and bl == NO_LOT and lo_b <= 0.0)
            one_lot = (
                layout == LAYOUT_LOTS and bl >= 0 and lo_b <= z_floor and inp.blk_up_min[pbi, pbj] > z_ceil
            )
            if bare or one_lot:
                tbx = math.inf
                tby = math.inf
                if sx != 0:
                    tbx = (((pbi + 1) * bsz if sx > 0 else pbi * bsz) * c - x0) / dx
                if sy != 0:
                    tby = (((pbj + 1) * bsz if sy > 0 else pbj * bsz) * c - y0) / dy
                tb_ = min(tbx, tby, t1)
                if one_lot and tb_ > ta:
                    s, nv = _slot(bl, vis, nv, thr, span)
                    if ta < span[s, 0]:
                        span[s, 0] = ta
                    if tb_ > span[s, 1]:
                        span[s, 1] = tb_
                if tb_ >= t1:
                    break
                out_of_raster = False
                if sx != 0:
                    i = _first_after(x0, dx, c, sx, math.floor((x0 + tb_ * dx) / c) - sx, tb_)
                    if i < 0 or i >= nx:
                        out_of_raster = True
                    else:
                        tx = (((i + 1) if sx > 0 else i) * c - x0) / dx
                if sy != 0 and not out_of_raster:
                    j = _first_after(y0, dy, c, sy, math.floor((y0 + tb_ * dy) / c) - sy, tb_)
                    if j < 0 or j >= ny:
                        out_of_raster = True
                    else:
                        ty = (((j + 1) if sy > 0 else j) * c - y0) / dy
                if out_of_raster:
                    break
                ta = tb_
                continue
        if vertical:
            tn = t1
            last = True
        else:
            tn = tx if tx < ty else ty
            last = tn >= t1
            if last:
                tn = t1
        if tn > ta or vertical:
            seg = (tn - ta) * length
            if not edge:
                lo_c = lower[i, j]
                up_c = upper[i, j]
                g = lots[i, j]
                street = layout == LAYOUT_LOTS and g == NO_LOT
                # Segment heights are >= 0: a cell that cannot stand above 0 m never blocks
                # (bare ground, or a street of the lots layout with no proven matter).
                if (street and lo_c <= 0.0) or up_c <= 0.0:
                    pass
                elif street:
                    for k in range(nz):
                        if not blocked[k] and _height(z0, gz[k], ta, tn, vertical) < lo_c:
                            blocked[k] = True
                else:
                    # The crossing height grows with the layer (z_at is monotone in z1), so the
                    # lowest and highest layers bound every layer's class; every segment height
                    # lies in [z_floor, z_ceil] (z_at stays between its endpoints), which decides
                    # most cells without computing one.
                    if up_c <= z_floor:
                        m_lo = z_floor
                        m_hi = z_floor
                    elif lo_c <= z_floor and up_c > z_ceil:
                        m_lo = lo_c
                        m_hi = z_ceil
                    else:
                        m_lo = _height(z0, gz[0], ta, tn, vertical)
                        m_hi = _height(z0, gz[top], ta, tn, vertical)
                    if m_lo >= up_c:
                        pass  # clear at every layer
                    elif m_hi < lo_c:
                        for k in range(nz):
                            blocked[k] = True  # blocked at every layer
                    elif layout == LAYOUT_LOTS and lo_c <= m_lo and m_hi < up_c:
                        # Uncertain at every layer: the lot's lowest crossing height at layer k
                        # is the segment's height at the earliest crossing start (rising
                        # segment) or the latest crossing end (falling one), read at the end.
                        s, nv = _slot(g, vis, nv, thr, span)
                        if ta < span[s, 0]:
                            span[s, 0] = ta
                        if tn > span[s, 1]:
                            span[s, 1] = tn
                    else:
                        for k in range(nz):
                            if blocked[k]:
                                continue
                            m = _height(z0, gz[k], ta, tn, vertical)
                            cls = _classify(lo_c, up_c, g, layout, m)
                            if cls == _BLOCK:
                                blocked[k] = True
                            elif cls == _UNSURE:
                                if layout == LAYOUT_LOTS:
                                    s, nv = _slot(g, vis, nv, thr, span)
                                    if m < thr[s, k]:
                                        thr[s, k] = m
                                else:
                                    pb = 1.0 - conditional_cdf(m, lo_c, up_c, gamma, h_min, h_max)
                                    hazard[k] += rate_per_m * seg * pb
            else:
                for k in range(nz):
                    if blocked[k]:
                        continue
                    m = _height(z0, gz[k], ta, tn, vertical)
                    clear = False
                    all_block = True
                    ul = 0.0
                    uu = 0.0
                    ug = NO_LOT
                    found = False
                    for di in range(wx + 1):
                        for dj in range(wy + 1):
                            ci = i - di
                            cj = j - dj
                            if ci < 0 or cj < 0 or ci >= nx or cj >= ny:
                                clear = True  # bare ground beyond the raster
                                continue
                            cls = _classify(lower[ci, cj], upper[ci, cj], lots[ci, cj], layout, m)
                            if cls == _CLEAR:
                                clear = True
                            elif cls == _UNSURE:
                                all_block = False
                                if not found:
                                    found = True
                                    ul = lower[ci, cj]
                                    uu = upper[ci, cj]
                                    ug = lots[ci, cj]
                    if clear:
                        continue
                    if all_block:
                        blocked[k] = True
                    elif layout == LAYOUT_LOTS:
                        s, nv = _slot(ug, vis, nv, thr, span)
                        if m < thr[s, k]:
                            thr[s, k] = m
                    else:
                        pb = 1.0 - conditional_cdf(m, ul, uu, gamma, h_min, h_max)
                        hazard[k] += rate_per_m * seg * pb
        if last:
            break
        stx = tx <= ty
        sty = ty <= tx
        if stx:
            i += sx
        if sty:
            j += sy
        if (stx and (i < 0 or i >= nx)) or (sty and (j < 0 or j >= ny)):
            break
        if stx:
            tx = (((i + 1) if sx > 0 else i) * c - x0) / dx
        if sty:
            ty = (((j + 1) if sy > 0 else j) * c - y0) / dy
        ta = tn
    for k in range(nz):
        if blocked[k]:
            out[k] = 0.0
            continue
        p = math.exp(-hazard[k]) if hazard[k] > 0.0 else 1.0
        for s in range(nv):
            g = vis[s]
            t = thr[s, k]
            if span[s, 0] <= span[s, 1]:
                if vertical:
                    t = min(t, min(z0, gz[k]))
                elif gz[k] >= z0:
                    t = min(t, z_at(z0, gz[k], span[s, 0]))
                else:
                    t = min(t, z_at(z0, gz[k], span[s, 1]))
            p *= conditional_cdf(t, inp.lot_lo[g], inp.lot_hi[g], gamma, h_min, h_max)
        out[k] = p


@numba.njit(cache=True, parallel=True, error_model="numpy")
def recompute_columns(
    inp: PlosInputs,
    bs: NDArray[np.float64],
    gx: NDArray[np.float64],
    gy: NDArray[np.float64],
    gz: NDArray[np.float64],
    cols: NDArray[np.int64],
    p_los: NDArray[np.float64],
) -> None:
    """P(LoS) of columns ``cols`` (flat i * ny + j) into ``p_los[i, j, :]``; parallel over chunks."""
    m = cols.shape[0]
    nx, ny = inp.lower.shape
    rows = nx + ny + 4
    n_chunks = (m + CHUNK_COLUMNS - 1) // CHUNK_COLUMNS
    stride = mix_stride(n_chunks) if n_chunks > 0 else 1
    for qq in numba.prange(n_chunks):
        q = (qq * stride) % n_chunks
        _columns_into(
            inp, bs, gx, gy, gz, cols, q * CHUNK_COLUMNS, min(m, (q + 1) * CHUNK_COLUMNS), rows, p_los
        )


@numba.njit(cache=True, error_model="numpy")
def recompute_columns_serial(
    inp: PlosInputs,
    bs: NDArray[np.float64],
    gx: NDArray[np.float64],
    gy: NDArray[np.float64],
    gz: NDArray[np.float64],
    cols: NDArray[np.int64],
    p_los: NDArray[np.float64],
) -> None:
    """:func:`recompute_columns` on the calling thread: the same per-column code, so the same
    results (columns are independent). For the few columns of an incremental update or a query,
    waking the thread pool costs more than the work (about a millisecond on a loaded machine)."""
    nx, ny = inp.lower.shape
    _columns_into(inp, bs, gx, gy, gz, cols, 0, cols.shape[0], nx + ny + 4, p_los)


@numba.njit(cache=True, error_model="numpy")
def _columns_into(
    inp: PlosInputs,
    bs: NDArray[np.float64],
    gx: NDArray[np.float64],
    gy: NDArray[np.float64],
    gz: NDArray[np.float64],
    cols: NDArray[np.int64],
    first: int,
    stop: int,
    rows: int,
    p_los: NDArray[np.float64],
) -> None:
    """P(LoS) of columns ``cols[first:stop]`` into ``p_los[i, j, :]``, with its own scratch
    (``rows`` ray rows): the per-column work of both recompute kernels."""
    nz = gz.shape[0]
    thr = np.empty((rows, nz))
    span = np.empty((rows, 2))
    vis = np.empty(rows, dtype=np.int64)
    blocked = np.empty(nz, dtype=np.bool_)
    hazard = np.empty(nz)
    out = np.empty(nz)
    for n in range(first, stop):
        i = cols[n] // gy.shape[0]
        j = cols[n] % gy.shape[0]
        column_probabilities(inp, bs[0], bs[1], bs[2], gx[i], gy[j], gz, out, thr, span, vis, blocked, hazard)
        for k in range(nz):
            p_los[i, j, k] = out[k]


@numba.njit(cache=True, parallel=True, error_model="numpy")
def point_probabilities(
    inp: PlosInputs, bs: NDArray[np.float64], pts: NDArray[np.float64], out: NDArray[np.float64]
) -> None:
    """P(LoS) of the segments BS -> pts[k] (n, 3) into ``out[k]``."""
    nx, ny = inp.lower.shape
    rows = nx + ny + 4
    n = pts.shape[0]
    n_chunks = (n + CHUNK_COLUMNS - 1) // CHUNK_COLUMNS
    for q in numba.prange(n_chunks):
        thr = np.empty((rows, 1))
        span = np.empty((rows, 2))
        vis = np.empty(rows, dtype=np.int64)
        blocked = np.empty(1, dtype=np.bool_)
        hazard = np.empty(1)
        one = np.empty(1)
        z = np.empty(1)
        for k in range(q * CHUNK_COLUMNS, min(n, (q + 1) * CHUNK_COLUMNS)):
            z[0] = pts[k, 2]
            column_probabilities(
                inp, bs[0], bs[1], bs[2], pts[k, 0], pts[k, 1], z, one, thr, span, vis, blocked, hazard
            )
            out[k] = one[0]


@numba.njit(cache=True, error_model="numpy")
def point_probabilities_serial(
    inp: PlosInputs, bs: NDArray[np.float64], pts: NDArray[np.float64], out: NDArray[np.float64]
) -> None:
    """:func:`point_probabilities` on the calling thread (same code per point, same results):
    for a step's few points, where a thread-pool wake-up costs more than the rays."""
    nx, ny = inp.lower.shape
    rows = nx + ny + 4
    thr = np.empty((rows, 1))
    span = np.empty((rows, 2))
    vis = np.empty(rows, dtype=np.int64)
    blocked = np.empty(1, dtype=np.bool_)
    hazard = np.empty(1)
    one = np.empty(1)
    z = np.empty(1)
    for k in range(pts.shape[0]):
        z[0] = pts[k, 2]
        column_probabilities(
            inp, bs[0], bs[1], bs[2], pts[k, 0], pts[k, 1], z, one, thr, span, vis, blocked, hazard
        )
        out[k] = one[0]


@numba.njit(cache=True, inline="always")
def _lower_index(axis: NDArray[np.float64], v: float) -> int:
    """The largest i with axis[i] <= v, clipped to [0, n - 2] (ascending axis, n >= 2)."""
    n = axis.shape[0]
    g = (v - axis[0]) / (axis[1] - axis[0])
    i = int(g) if g > 0.0 else 0
    i = min(i, n - 1)
    while i + 1 < n and axis[i + 1] <= v:
        i += 1
    while i >= 0 and axis[i] > v:
        i -= 1
    return min(max(i, 0), n - 2)


@numba.njit(cache=True, error_model="numpy")
def interpolate(
    gx: NDArray[np.float64],
    gy: NDArray[np.float64],
    gz: NDArray[np.float64],
    table: NDArray[np.float64],
    p: NDArray[np.float64],
    out: NDArray[np.float64],
) -> None:
    """Trilinear interpolation of ``table`` (nx, ny, nz) at points ``p`` (n, 3) inside the grid."""
    for k in range(p.shape[0]):
        i = _lower_index(gx, p[k, 0])
        j = _lower_index(gy, p[k, 1])
        m = _lower_index(gz, p[k, 2])
        wx = (p[k, 0] - gx[i]) / (gx[i + 1] - gx[i])
        wy = (p[k, 1] - gy[j]) / (gy[j + 1] - gy[j])
        wz = (p[k, 2] - gz[m]) / (gz[m + 1] - gz[m])
        v = 0.0
        for ddx in range(2):
            for ddy in range(2):
                for ddz in range(2):
                    w = (wx if ddx else 1 - wx) * (wy if ddy else 1 - wy) * (wz if ddz else 1 - wz)
                    v += w * table[i + ddx, j + ddy, m + ddz]
        out[k] = v


@numba.njit(cache=True, error_model="numpy")
def take_dirty_corners(
    gx: NDArray[np.float64], gy: NDArray[np.float64], p: NDArray[np.float64], dirty: NDArray[np.uint8]
) -> NDArray[np.int64]:
    """The dirty columns (flat i * ny + j, each once) among the four that a trilinear query at
    each point reads; their flags become 0 (the caller recomputes them)."""
    ny = gy.shape[0]
    out = np.empty(4 * p.shape[0], dtype=np.int64)
    n = 0
    for k in range(p.shape[0]):
        i = _lower_index(gx, p[k, 0])
        j = _lower_index(gy, p[k, 1])
        for ddx in range(2):
            for ddy in range(2):
                col = (i + ddx) * ny + j + ddy
                if dirty[col]:
                    dirty[col] = 0
                    out[n] = col
                    n += 1
    return out[:n]
