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
    out: list[tuple[float, float, float, float, float]] = []
    for k, sl in enumerate(ndimage.find_objects(labels)):
        assert sl is not None
        ox, oy = sl[0].start, sl[1].start
        area = (sl[0].stop - ox) * (sl[1].stop - oy)
        if count[k + 1] >= min_fill * area and band_lo[k + 1] == band_hi[k + 1]:
            out.append(
                (ox * cell_m, oy * cell_m, sl[0].stop * cell_m, sl[1].stop * cell_m, float(top[k + 1]))
            )
            continue
        mask = labels[sl] == k + 1
        sub = np.where(mask, lower[sl], 0.0)
        for i0, i1, j0, j1 in _rectangles(mask, band[sl]):
            h = float(sub[i0:i1, j0:j1].max())
            out.append(((ox + i0) * cell_m, (oy + j0) * cell_m, (ox + i1) * cell_m, (oy + j1) * cell_m, h))
    return np.asarray(out, dtype=float).reshape(-1, 5)


def _rectangles(
    mask: NDArray[np.bool_], band: NDArray[np.int64] | None = None
) -> list[tuple[int, int, int, int]]:
    """Exact cover of a mask by rectangles ``(i0, i1, j0, j1)``: runs along j of one ``band``
    value (all one when None), merged across i while run and band stay the same."""
    if band is None:
        band = np.zeros(mask.shape, dtype=np.int64)
    done: list[tuple[int, int, int, int]] = []
    open_: dict[tuple[int, int, int], int] = {}  # (j0, j1, band) -> i0
    for i in range(mask.shape[0] + 1):
        runs: set[tuple[int, int, int]] = set()
        if i < mask.shape[0]:
            m, b = mask[i], band[i]
            # A run starts where the mask starts or the band changes inside the mask.
            start = m & np.concatenate([[True], ~m[:-1] | (b[1:] != b[:-1])])
            stop = m & np.concatenate([~m[1:] | (b[1:] != b[:-1]), [True]])
            runs = {
                (int(a), int(e) + 1, int(b[a]))
                for a, e in zip(np.flatnonzero(start), np.flatnonzero(stop), strict=True)
            }
        for run in [r for r in open_ if r not in runs]:
            done.append((open_.pop(run), i, run[0], run[1]))
        for run in runs:
            open_.setdefault(run, i)
    return done


def face_distance_m(boxes: FloatArray, points_m: FloatArray) -> FloatArray:
    """L-infinity face distance ``max(x0 - x, x - x1, y0 - y, y - y1, z - h)``, (n_boxes, n_points)."""
    b = boxes[:, None, :]
    p = np.asarray(points_m, dtype=float).reshape(-1, 3)[None, :, :]
    s = np.stack(
        [
            b[..., 0] - p[..., 0],
            p[..., 0] - b[..., 2],
            b[..., 1] - p[..., 1],
            p[..., 1] - b[..., 3],
            p[..., 2] - b[..., 4],
        ],
        axis=-1,
    )
    return np.asarray(s.max(axis=-1))


def nearest_boxes(boxes: FloatArray, path_m: FloatArray, count: int) -> FloatArray:
    """The ``count`` boxes closest (face distance) to any point of a path, closest first."""
    if boxes.shape[0] <= count:
        return boxes
    d = face_distance_m(boxes, path_m).min(axis=1)
    order = np.argsort(d, kind="stable")[:count]
    return boxes[order]
