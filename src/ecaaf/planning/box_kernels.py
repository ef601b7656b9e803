"""Compiled pieces of :func:`ecaaf.planning.obstacles.building_boxes`: the 4-connected components
of a raster's obstacle cells with their statistics, and the cover of a component by rectangles
whose heights spread over at most a band.

One pass per replanning step over the planner's ~240 x 240-cell window: labelling by flood fill
in raster order numbers the components in order of first appearance, as ``scipy.ndimage.label``
(4-connectivity) does, so the boxes come out in the order the SciPy version gave them (the
nearest-box selection breaks ties by position). The SciPy version (label, find_objects, a
per-component Python loop) cost ~1 ms per step, the largest Python cost of a replan.
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@numba.njit(cache=True)
def _joins(lo: float, hi: float, wall: bool, h: float, wall_m: float, spread_m: float) -> bool:
    """Whether a cell of height ``h`` may join a rectangle of heights [lo, hi] (walls or not)."""
    if (h >= wall_m) != wall:
        return False
    return wall or (max(hi, h) - min(lo, h) <= spread_m)


@numba.njit(cache=True)
def band_rectangles(
    mask: NDArray[np.bool_], height: FloatArray, wall_m: float, spread_m: float
) -> tuple[NDArray[np.int64], FloatArray]:
    """Cover of ``mask`` by rectangles ``(i0, i1, j0, j1)`` whose heights spread over at most
    ``spread_m`` (cells at or above ``wall_m`` only with each other), with each rectangle's
    highest ``height`` (per replan the planner covers a few hundred components; the
    row-by-row NumPy version cost ~25 ms).

    Row by row: a run is a maximal stretch of masked cells, grown greedily along j while its
    spread stays within ``spread_m``; the previous row's runs are the open rectangles
    (disjoint, sorted by j0), and one continues while the next row has a run of the identical
    extent that keeps the combined spread within ``spread_m``. Output order: by closing row,
    then j0.
    """
    ni, nj = mask.shape
    out = np.empty((ni * nj, 4), dtype=np.int64)
    top = np.empty(ni * nj)
    n_out = 0
    # Open rectangles and this row's runs: j0, j1, first row, lowest and highest height, wall.
    o_j0 = np.empty(nj + 1, dtype=np.int64)
    o_j1 = np.empty(nj + 1, dtype=np.int64)
    o_i0 = np.empty(nj + 1, dtype=np.int64)
    o_lo, o_hi = np.empty(nj + 1), np.empty(nj + 1)
    o_w = np.empty(nj + 1, dtype=np.bool_)
    c_j0 = np.empty(nj + 1, dtype=np.int64)
    c_j1 = np.empty(nj + 1, dtype=np.int64)
    c_i0 = np.empty(nj + 1, dtype=np.int64)
    c_lo, c_hi = np.empty(nj + 1), np.empty(nj + 1)
    c_w = np.empty(nj + 1, dtype=np.bool_)
    n_open = 0
    for i in range(ni + 1):
        n_cur = 0
        if i < ni:
            j = 0
            while j < nj:
                if mask[i, j]:
                    a = j
                    lo = hi = height[i, a]
                    w = height[i, a] >= wall_m
                    while (
                        j + 1 < nj
                        and mask[i, j + 1]
                        and _joins(lo, hi, w, height[i, j + 1], wall_m, spread_m)
                    ):
                        j += 1
                        lo, hi = min(lo, height[i, j]), max(hi, height[i, j])
                    c_j0[n_cur], c_j1[n_cur], c_i0[n_cur] = a, j + 1, i
                    c_lo[n_cur], c_hi[n_cur], c_w[n_cur] = lo, hi, w
                    n_cur += 1
                j += 1
        # Two pointers over both sorted run lists: an identical run continues its rectangle.
        q = 0
        for r in range(n_open):
            while q < n_cur and c_j0[q] < o_j0[r]:
                q += 1
            if (
                q < n_cur
                and c_j0[q] == o_j0[r]
                and c_j1[q] == o_j1[r]
                and c_w[q] == o_w[r]
                and (o_w[r] or max(o_hi[r], c_hi[q]) - min(o_lo[r], c_lo[q]) <= spread_m)
            ):
                c_i0[q] = o_i0[r]
                c_lo[q], c_hi[q] = min(o_lo[r], c_lo[q]), max(o_hi[r], c_hi[q])
                continue
            out[n_out, 0], out[n_out, 1], out[n_out, 2], out[n_out, 3] = o_i0[r], i, o_j0[r], o_j1[r]
            top[n_out] = o_hi[r]
            n_out += 1
        for q in range(n_cur):
            o_j0[q], o_j1[q], o_i0[q] = c_j0[q], c_j1[q], c_i0[q]
            o_lo[q], o_hi[q], o_w[q] = c_lo[q], c_hi[q], c_w[q]
        n_open = n_cur
    return out[:n_out], top[:n_out]


@numba.njit(cache=True)
def component_boxes(
    lower: FloatArray, threshold_m: float, min_fill: float, wall_m: float, band_m: float
) -> FloatArray:
    """(n, 5) boxes ``(i0, i1, j0, j1, h)`` in cells of the components of ``lower > threshold_m``
    (see :func:`ecaaf.planning.obstacles.building_boxes`), component by component in order of
    first appearance: a component that fills its bounding box at least ``min_fill`` and whose
    heights form one class (all walls, or no wall and a spread within ``band_m``) is its
    bounding box at its highest height, any other its :func:`band_rectangles`."""
    ni, nj = lower.shape
    label = np.zeros((ni, nj), dtype=np.int64)  # 0: no obstacle; k + 1: component k
    stack = np.empty(ni * nj, dtype=np.int64)
    n_max = ni * nj // 2 + 1  # 4-connected components of a raster: at most one in two cells
    count = np.zeros(n_max, dtype=np.int64)
    top = np.zeros(n_max)
    low = np.full(n_max, np.inf)
    walls = np.zeros(n_max, dtype=np.int64)
    bbox = np.empty((n_max, 4), dtype=np.int64)  # i0, i1, j0, j1 (half-open)
    n = 0
    for si in range(ni):
        for sj in range(nj):
            if label[si, sj] != 0 or not lower[si, sj] > threshold_m:
                continue
            n += 1
            k = n - 1
            label[si, sj] = n
            bbox[k, 0], bbox[k, 1], bbox[k, 2], bbox[k, 3] = si, si + 1, sj, sj + 1
            sp = 0
            stack[sp] = si * nj + sj
            sp += 1
            while sp > 0:
                sp -= 1
                i = stack[sp] // nj
                j = stack[sp] % nj
                v = lower[i, j]
                count[k] += 1
                top[k] = max(top[k], v)
                low[k] = min(low[k], v)
                if v >= wall_m:
                    walls[k] += 1
                bbox[k, 0], bbox[k, 1] = min(bbox[k, 0], i), max(bbox[k, 1], i + 1)
                bbox[k, 2], bbox[k, 3] = min(bbox[k, 2], j), max(bbox[k, 3], j + 1)
                for a, b in ((i - 1, j), (i + 1, j), (i, j - 1), (i, j + 1)):
                    if 0 <= a < ni and 0 <= b < nj and label[a, b] == 0 and lower[a, b] > threshold_m:
                        label[a, b] = n
                        stack[sp] = a * nj + b
                        sp += 1
    out = np.empty((count[:n].sum() if n else 0, 5))
    m = 0
    for k in range(n):
        i0, i1, j0, j1 = bbox[k, 0], bbox[k, 1], bbox[k, 2], bbox[k, 3]
        area = (i1 - i0) * (j1 - j0)
        one_class = walls[k] == count[k] or (walls[k] == 0 and top[k] - low[k] <= band_m)
        if count[k] >= min_fill * area and one_class:
            out[m, 0], out[m, 1], out[m, 2], out[m, 3], out[m, 4] = i0, i1, j0, j1, top[k]
            m += 1
            continue
        mask = label[i0:i1, j0:j1] == k + 1
        rects, heights = band_rectangles(mask, np.ascontiguousarray(lower[i0:i1, j0:j1]), wall_m, band_m)
        for r in range(rects.shape[0]):
            out[m, 0], out[m, 1] = rects[r, 0] + i0, rects[r, 1] + i0
            out[m, 2], out[m, 3] = rects[r, 2] + j0, rects[r, 3] + j0
            out[m, 4] = heights[r]
            m += 1
    return out[:m]
