"""Independent reference: ray vs every box by the slab method (no raster, no DDA).

Written separately from :mod:`ecaaf.geometry.raycast`: each ray is intersected with every
building box ``[x0, x1] x [y0, y1] x [0, h]`` and with the ground plane; the nearest
intersection wins, and the axis of the entering slab says roof (z) or wall (x, y).
"""

from __future__ import annotations

import numpy as np

from ecaaf.geometry.raycast import KIND_EXIT, KIND_GROUND, KIND_NONE, KIND_ROOF, KIND_WALL


def brute_force_rays(boxes, size_m, origin, dirs, max_range_m):  # type: ignore[no-untyped-def]
    """Per ray: (range or inf, kind code, hit point) against the box list."""
    o = np.asarray(origin, dtype=float)
    d = np.asarray(dirs, dtype=float).reshape(-1, 3)
    n = d.shape[0]
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
    best_t = np.full(n, np.inf)
    best_kind = np.full(n, KIND_NONE, dtype=np.int8)
    for x0, y0, x1, y1, h in np.asarray(boxes, dtype=float).reshape(-1, 5):
        lo = np.array([x0, y0, 0.0])
        hi = np.array([x1, y1, h])
        with np.errstate(invalid="ignore"):
            ta = (lo - o) * inv
            tb = (hi - o) * inv
        tmin = np.where(np.isnan(ta), -np.inf, np.minimum(ta, tb))
        tmax = np.where(np.isnan(ta), np.inf, np.maximum(ta, tb))
        # a ray parallel to a slab and outside it never enters the box
        outside = (d == 0) & ((o < lo) | (o > hi))
        t_enter = tmin.max(axis=1)
        t_exit = tmax.min(axis=1)
        axis = tmin.argmax(axis=1)
        ok = (t_enter <= t_exit) & (t_enter > 0) & ~outside.any(axis=1)
        better = ok & (t_enter < best_t)
        best_t[better] = t_enter[better]
        best_kind[better] = np.where(axis[better] == 2, KIND_ROOF, KIND_WALL)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_ground = np.where(d[:, 2] < 0, -o[2] / d[:, 2], np.inf)
    g = t_ground < best_t
    best_t[g] = t_ground[g]
    best_kind[g] = KIND_GROUND
    # leaving the mapped rectangle
    sx, sy = size_m
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = np.where(d[:, 0] > 0, (sx - o[0]) / d[:, 0], np.where(d[:, 0] < 0, -o[0] / d[:, 0], np.inf))
        ty = np.where(d[:, 1] > 0, (sy - o[1]) / d[:, 1], np.where(d[:, 1] < 0, -o[1] / d[:, 1], np.inf))
    t_map = np.minimum(tx, ty)
    kind = best_kind.copy()
    rng = best_t.copy()
    exit_first = t_map < best_t
    kind[exit_first] = KIND_EXIT
    rng[exit_first] = np.inf
    too_far = np.isfinite(rng) & (rng > max_range_m)
    kind[too_far] = KIND_NONE
    rng[too_far] = np.inf
    far_exit = (kind == KIND_EXIT) & (t_map >= max_range_m)
    kind[far_exit] = KIND_NONE
    pts = o + np.where(np.isfinite(rng), rng, np.nan)[:, None] * d
    return rng, kind, pts
