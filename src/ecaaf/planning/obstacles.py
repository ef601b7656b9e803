"""Building boxes for the MPC's smooth collision constraints, from the belief's obstacle raster.

Each 4-connected component of cells with a proven roof (``lower_m > 0``) becomes one box: its
bounding rectangle, with the component's highest lower bound as height. The box contains every
obstacle cell of its component, so clearing the boxes clears the raster (conservative; exact for
the rectangular buildings of a Manhattan city; for L-shaped GeoJSON footprints the box also
covers the notch). Wall-hit lower bounds vary cell by cell, which would shatter an exact box
decomposition into hundreds of slivers; one box per building keeps "the ~8 nearest" meaningful.
A component whose cells span several height bands (the cautious raster joins walls of unseen
height with street cells crossed above) is split into rectangles of one band each, so that no
box raises the cells it covers by more than a band (see :func:`building_boxes`).
"""

from __future__ import annotations

import hashlib
import math

import numba
import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from ecaaf.planning.belief import FloatArray


def raster_key(lower_m: FloatArray) -> str:
    """Content hash of a raster (cheap cache key: the belief has no version counter)."""
    a = np.ascontiguousarray(lower_m, dtype=np.float64)
    return hashlib.blake2b(a.tobytes(), digest_size=16).hexdigest() + str(a.shape)


def building_boxes(
    lower_m: FloatArray,
    cell_m: float,
    min_height_m: float = 0.0,
    min_fill: float = 1.0,
    wall_height_m: float = math.inf,
    band_m: float = 5.0,
) -> FloatArray:
    """(n, 5) boxes ``(x0, y0, x1, y1, h)``, m, covering every cell with ``lower_m > min_height_m``.

    ``min_height_m``: cells whose proven roof is this low can never be hit (the planner passes
    ``z_min - safety margin``); the explored map holds such low lower bounds in street cells
    (ground and wall-foot hits), and counting them merged whole blocks with the street between
    them into one bounding box that contained the UAV (every MPC solve then infeasible).
    A component whose bounding box is less than ``min_fill`` occupied (default: any free cell)
    is split into rectangles (runs of cells merged across rows) so that no box covers free
    space: at 0.7 an 84 m x 81 m box of blocks joined by cells crossed above held the UAV in
    its street (small city, seed 3: every solve infeasible).

    Height bands: a box's height is the highest cell it covers, so a box must not join cells of
    very different heights. A component whose heights span more than one band of ``band_m``
    (heights at or above ``wall_height_m`` count as one band: no altitude flies over them) is
    split into rectangles within one band each, so no box raises a cell it covers by more than
    ``band_m`` (or above a wall). Without it the street cells only crossed above (the cautious
    raster: ``upper - margin``, 7-36 m) joined the walls of unseen height (150 m) on both
    sides into rectangles 150 m high across the street; the MPC saw the street closed and the
    UAV hovered until the stall window ran out (campaign tests 8 ECAAF, 6 Baseline).
    """
    lower = np.asarray(lower_m, dtype=float)
    occupied = lower > max(min_height_m, 0.0)
    labels, n = ndimage.label(occupied)
    if n == 0:
        return np.zeros((0, 5))
    band = np.floor(np.minimum(lower, wall_height_m) / band_m).astype(np.int64)
    band = np.where(lower >= wall_height_m, np.iinfo(np.int64).max, band)
    flat = labels.ravel()
    count = np.bincount(flat, minlength=n + 1)
    top = np.zeros(n + 1)
    np.maximum.at(top, flat, lower.ravel())
    band_lo = np.full(n + 1, np.iinfo(np.int64).max)
    np.minimum.at(band_lo, flat, band.ravel())
    band_hi = np.full(n + 1, np.iinfo(np.int64).min)
    np.maximum.at(band_hi, flat, band.ravel())
    whole: list[int] = []  # components that are one filled rectangle of one band
    parts: list[FloatArray] = []  # (m, 5) split components, in cells
    part_of: list[NDArray[np.intp]] = []
    slices = ndimage.find_objects(labels)
    for k, sl in enumerate(slices):
        assert sl is not None
        area = (sl[0].stop - sl[0].start) * (sl[1].stop - sl[1].start)
        if count[k + 1] >= min_fill * area and band_lo[k + 1] == band_hi[k + 1]:
            whole.append(k)
            continue
        rects, heights = _band_rectangles(
            labels[sl] == k + 1, np.ascontiguousarray(band[sl]), np.ascontiguousarray(lower[sl])
        )
        offset = np.array([sl[0].start, sl[0].start, sl[1].start, sl[1].start])
        parts.append(np.column_stack([rects + offset, heights]))
        part_of.append(np.full(rects.shape[0], k))
    # In component order (a stable sort: the nearest-box selection breaks ties by position).
    sl_arr = np.array(
        [[slices[k][0].start, slices[k][0].stop, slices[k][1].start, slices[k][1].stop] for k in whole],
        dtype=float,
    ).reshape(-1, 4)
    cells = np.vstack([np.column_stack([sl_arr, top[np.asarray(whole, dtype=np.intp) + 1]]), *parts])
    cells = cells[np.argsort(np.concatenate([np.asarray(whole, dtype=np.intp), *part_of]), kind="stable")]
    boxes = np.empty_like(cells)
    boxes[:, [0, 2]] = cells[:, [0, 1]] * cell_m
    boxes[:, [1, 3]] = cells[:, [2, 3]] * cell_m
    boxes[:, 4] = cells[:, 4]
    return boxes


def _rectangles(
    mask: NDArray[np.bool_], band: NDArray[np.int64] | None = None
) -> list[tuple[int, int, int, int]]:
    """Exact cover of a mask by rectangles ``(i0, i1, j0, j1)``: runs along j of one ``band``
    value (all one when None), merged across i while run and band stay the same."""
    if band is None:
        band = np.zeros(mask.shape, dtype=np.int64)
    rects, _ = _band_rectangles(
        np.ascontiguousarray(mask, dtype=np.bool_),
        np.ascontiguousarray(band, dtype=np.int64),
        np.zeros(mask.shape),
    )
    return [(int(a), int(b), int(c), int(d)) for a, b, c, d in rects]


@numba.njit(cache=True)
def _band_rectangles(
    mask: NDArray[np.bool_], band: NDArray[np.int64], height: FloatArray
) -> tuple[NDArray[np.int64], FloatArray]:
    """:func:`_rectangles` compiled, with each rectangle's highest ``height`` (per replan the
    planner covers a few hundred components; the row-by-row NumPy version cost ~25 ms).

    Row by row: a run is a maximal stretch of masked cells of one band; the previous row's runs
    are the open rectangles (disjoint, sorted by j0), and one continues while the next row has
    the identical run. Output order: by closing row, then j0.
    """
    ni, nj = mask.shape
    out = np.empty((ni * nj, 4), dtype=np.int64)
    top = np.empty(ni * nj)
    n_out = 0
    o_j0 = np.empty(nj + 1, dtype=np.int64)  # open runs: j0, j1, band, first row
    o_j1 = np.empty(nj + 1, dtype=np.int64)
    o_b = np.empty(nj + 1, dtype=np.int64)
    o_i0 = np.empty(nj + 1, dtype=np.int64)
    c_j0 = np.empty(nj + 1, dtype=np.int64)  # this row's runs
    c_j1 = np.empty(nj + 1, dtype=np.int64)
    c_b = np.empty(nj + 1, dtype=np.int64)
    c_i0 = np.empty(nj + 1, dtype=np.int64)
    n_open = 0
    for i in range(ni + 1):
        n_cur = 0
        if i < ni:
            j = 0
            while j < nj:
                if mask[i, j]:
                    a = j
                    while j + 1 < nj and mask[i, j + 1] and band[i, j + 1] == band[i, a]:
                        j += 1
                    c_j0[n_cur], c_j1[n_cur], c_b[n_cur], c_i0[n_cur] = a, j + 1, band[i, a], i
                    n_cur += 1
                j += 1
        # Two pointers over both sorted run lists: an identical run continues its rectangle.
        q = 0
        for r in range(n_open):
            while q < n_cur and c_j0[q] < o_j0[r]:
                q += 1
            if q < n_cur and c_j0[q] == o_j0[r] and c_j1[q] == o_j1[r] and c_b[q] == o_b[r]:
                c_i0[q] = o_i0[r]
                continue
            i0, j0, j1 = o_i0[r], o_j0[r], o_j1[r]
            h = -np.inf
            for ii in range(i0, i):
                for jj in range(j0, j1):
                    h = max(h, height[ii, jj])
            out[n_out, 0], out[n_out, 1], out[n_out, 2], out[n_out, 3] = i0, i, j0, j1
            top[n_out] = h
            n_out += 1
        for q in range(n_cur):
            o_j0[q], o_j1[q], o_b[q], o_i0[q] = c_j0[q], c_j1[q], c_b[q], c_i0[q]
        n_open = n_cur
    return out[:n_out], top[:n_out]


def face_distance_m(boxes: FloatArray, points_m: FloatArray) -> FloatArray:
    """L-infinity face distance ``max(x0 - x, x - x1, y0 - y, y - y1, z - h)``, (n_boxes, n_points).

    Compiled (:func:`_face_distance`): the (boxes, points, 5) stack and its reduction cost ~2 ms
    per replanning step; the max of the same five differences is the same number.
    """
    b = np.ascontiguousarray(boxes, dtype=np.float64).reshape(-1, 5)
    p = np.ascontiguousarray(np.asarray(points_m, dtype=np.float64).reshape(-1, 3))
    if not (np.isfinite(b).all() and np.isfinite(p).all()):  # NaN: numpy's max propagates it
        q = p[None, :, :]
        s = np.stack(
            [
                b[:, None, 0] - q[..., 0],
                q[..., 0] - b[:, None, 2],
                b[:, None, 1] - q[..., 1],
                q[..., 1] - b[:, None, 3],
                q[..., 2] - b[:, None, 4],
            ],
            axis=-1,
        )
        return np.asarray(s.max(axis=-1))
    return _face_distance(b, p)


@numba.njit(cache=True)
def _face_distance(b: FloatArray, p: FloatArray) -> FloatArray:
    out = np.empty((b.shape[0], p.shape[0]))
    for k in range(b.shape[0]):
        for n in range(p.shape[0]):
            x, y, z = p[n, 0], p[n, 1], p[n, 2]
            out[k, n] = max(b[k, 0] - x, x - b[k, 2], b[k, 1] - y, y - b[k, 3], z - b[k, 4])
    return out


def nearest_boxes(boxes: FloatArray, path_m: FloatArray, count: int) -> FloatArray:
    """The ``count`` boxes closest (face distance) to any point of a path, closest first."""
    if boxes.shape[0] <= count:
        return boxes
    d = face_distance_m(boxes, path_m).min(axis=1)
    order = np.argsort(d, kind="stable")[:count]
    return boxes[order]
