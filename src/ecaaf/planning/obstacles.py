"""Building boxes for the MPC's smooth collision constraints, from the belief's obstacle raster.

Each 4-connected component of cells with a proven roof (``lower_m > 0``) becomes one box: its
bounding rectangle, with the component's highest lower bound as height. The box contains every
obstacle cell of its component, so clearing the boxes clears the raster (conservative; exact for
the rectangular buildings of a Manhattan city; for L-shaped GeoJSON footprints the box also
covers the notch). Wall-hit lower bounds vary cell by cell, which would shatter an exact box
decomposition into hundreds of slivers; one box per building keeps "the ~8 nearest" meaningful.
"""

from __future__ import annotations

import hashlib

import numpy as np
from scipy import ndimage

from ecaaf.planning.belief import FloatArray


def raster_key(lower_m: FloatArray) -> str:
    """Content hash of a raster (cheap cache key: the belief has no version counter)."""
    a = np.ascontiguousarray(lower_m, dtype=np.float64)
    return hashlib.blake2b(a.tobytes(), digest_size=16).hexdigest() + str(a.shape)


def building_boxes(lower_m: FloatArray, cell_m: float) -> FloatArray:
    """(n, 5) boxes ``(x0, y0, x1, y1, h)``, m, one per connected roof component."""
    occupied = np.asarray(lower_m) > 0
    labels, n = ndimage.label(occupied)
    if n == 0:
        return np.zeros((0, 5))
    tops = ndimage.maximum(lower_m, labels, index=np.arange(1, n + 1))
    out = np.empty((n, 5))
    for k, sl in enumerate(ndimage.find_objects(labels)):
        assert sl is not None
        out[k] = (
            sl[0].start * cell_m,
            sl[1].start * cell_m,
            sl[0].stop * cell_m,
            sl[1].stop * cell_m,
            tops[k],
        )
    return out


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
