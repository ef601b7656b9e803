"""Column-coherent exact ray casting for an azimuth/elevation ray grid (the depth camera's fast path).

When every column of rays shares one world azimuth (the camera's rays are ``az_j`` x ``el_k``,
:mod:`ecaaf.vision.camera`), all rays of a column lie in one vertical half-plane and cross the
*same* raster cells in the same order. One 2D walk (Amanatides & Woo) per column then serves all
its rays. Along the walk, with horizontal distance s, ray k is at ``z_k(s) = oz + s tan(el_k)``
and at range ``t = s / cos(el_k)``; the exact per-cell tests are those of
:mod:`ecaaf.geometry.raycast` (wall if ``z(s0) < h``, roof if ``z(s1) < h``, else free).

Why the walk is O(cells + rays) per column, not O(cells x rays): for ``s > 0`` the heights of
the rays are ordered like their elevations, so

- if the lowest active ray passes above a cell's roof, every higher ray does too, and its lowest
  height in the cell is the free-space upper bound of the column's rays there;
- rays therefore end by a hit in elevation order from the bottom, and by the range limit
  ``R cos(el_k)`` (unimodal in k) from the bottom or the top: the active rays stay a contiguous
  index range ``[lo, hi)``, and each cell only looks at the rays that end in it plus one more.

The result is identical to casting each ray on its own (the tests check both against an
independent slab-method caster).
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from ecaaf.geometry.raycast import (
    KIND_EXIT,
    KIND_GROUND,
    KIND_NONE,
    KIND_ROOF,
    KIND_WALL,
    TraceResult,
    TraceScratch,
    first_crossing,
    gather_evidence,
    touch_cell,
)


@njit(cache=True)
def _columns_kernel(
    heights,
    cell_m,
    origin,
    az,
    tan_el,
    sec_el,
    s_max,
    rows,
    max_range_m,
    out_len,
    out_kind,
    out_ix,
    out_iy,
    s_exact,
    s_lower,
    s_upper,
    s_stamp,
    s_touched,
):
    nx, ny = heights.shape
    ox, oy, oz = origin[0], origin[1], origin[2]
    n_el = tan_el.size
    n_touched = 0
    visited = 0
    for j in range(az.size):
        ux = np.cos(az[j])
        uy = np.sin(az[j])
        ix = min(int(np.floor(ox / cell_m)), nx - 1)
        iy = min(int(np.floor(oy / cell_m)), ny - 1)
        sx = 1 if ux > 0 else -1
        sy = 1 if uy > 0 else -1
        tx, tdx = first_crossing(ix, ox, ux, cell_m)
        ty, tdy = first_crossing(iy, oy, uy, cell_m)
        lo = 0
        hi = n_el
        s0 = 0.0
        while True:
            visited += 1
            s1 = min(tx, ty)
            h = heights[ix, iy]
            flat = ix * ny + iy
            free_min = np.inf
            # bottom: rays that end in this cell, then the first one that crosses it
            while lo < hi:
                k = lo
                out = rows[k] * az.size + j
                z0 = oz + s0 * tan_el[k]
                if z0 < h:  # enters the column below its roof
                    out_len[out] = s0 * sec_el[k]
                    out_kind[out] = KIND_WALL
                    out_ix[out] = ix
                    out_iy[out] = iy
                    n_touched = touch_cell(flat, s_stamp, s_touched, n_touched)
                    s_lower[flat] = max(s_lower[flat], z0)
                    lo += 1
                    continue
                s_end = min(s1, s_max[k])
                z1 = oz + s_end * tan_el[k]
                if z1 < h:  # descends through the roof plane inside the cell
                    s_hit = (h - oz) / tan_el[k]
                    out_len[out] = s_hit * sec_el[k]
                    out_kind[out] = KIND_GROUND if h == 0.0 else KIND_ROOF
                    out_ix[out] = ix
                    out_iy[out] = iy
                    n_touched = touch_cell(flat, s_stamp, s_touched, n_touched)
                    s_exact[flat] = max(s_exact[flat], max(oz + s_hit * tan_el[k], 0.0))
                    lo += 1
                    continue
                free_min = min(free_min, min(z0, z1))
                if s_max[k] <= s1:  # reached the maximum range inside the cell
                    out_len[out] = max_range_m
                    out_kind[out] = KIND_NONE
                    out_ix[out] = -1
                    out_iy[out] = -1
                    lo += 1
                    continue
                break
            # top: steep upward rays that reach the maximum range here (all above ray lo)
            while hi > lo and s_max[hi - 1] <= s1:
                out = rows[hi - 1] * az.size + j
                out_len[out] = max_range_m
                out_kind[out] = KIND_NONE
                out_ix[out] = -1
                out_iy[out] = -1
                hi -= 1
            if free_min < np.inf:
                s_upper[flat] = min(s_upper[flat], free_min)
            if lo >= hi:
                break
            step_x = tx <= ty
            s0 = s1
            ix += sx if step_x else 0
            iy += 0 if step_x else sy
            tx += tdx if step_x else 0.0
            ty += 0.0 if step_x else tdy
            if ix < 0 or ix >= nx or iy < 0 or iy >= ny:
                for k in range(lo, hi):
                    out = rows[k] * az.size + j
                    out_len[out] = s0 * sec_el[k]
                    out_kind[out] = KIND_EXIT
                    out_ix[out] = -1
                    out_iy[out] = -1
                break
    cells, ex, lw, up = gather_evidence(s_exact, s_lower, s_upper, s_stamp, s_touched, n_touched)
    return cells, ex, lw, up, visited


def cast_grid(
    heights_m: NDArray[np.float64],
    cell_m: float,
    origin_m: NDArray[np.float64],
    azimuth_rad: NDArray[np.float64],
    elevation_rad: NDArray[np.float64],
    max_range_m: float,
    scratch: TraceScratch | None = None,
) -> TraceResult:
    """Cast the ray grid ``elevation_rad`` (H,) x ``azimuth_rad`` (W,) from ``origin_m``.

    Per-ray outputs are flattened row-major over ``(H, W)`` in the order given. Elevations must
    lie strictly inside (-90, 90) deg; the origin inside the map and above its cell's roof.
    ``cells_visited`` counts the columns' 2D cell steps (each serves all rays of a column).
    """
    el = np.asarray(elevation_rad, dtype=np.float64).ravel()
    az = np.ascontiguousarray(azimuth_rad, dtype=np.float64).ravel()
    if np.any(np.abs(el) >= np.pi / 2):
        raise ValueError("cast_grid: elevations must lie strictly inside (-90, 90) deg")
    order = np.argsort(el, kind="stable")  # ascending elevation
    el_sorted = el[order]
    h = np.ascontiguousarray(heights_m, dtype=np.float64)
    if scratch is None or scratch.shape != h.shape:
        scratch = TraceScratch(h.shape)
    n = el.size * az.size
    out_len = np.empty(n)
    out_kind = np.empty(n, dtype=np.int8)
    out_ix = np.empty(n, dtype=np.int64)
    out_iy = np.empty(n, dtype=np.int64)
    cells, ex, lo, up, visited = _columns_kernel(
        h,
        float(cell_m),
        np.ascontiguousarray(origin_m, dtype=np.float64),
        az,
        np.tan(el_sorted),
        1.0 / np.cos(el_sorted),
        float(max_range_m) * np.cos(el_sorted),
        order.astype(np.int64),
        float(max_range_m),
        out_len,
        out_kind,
        out_ix,
        out_iy,
        scratch.exact,
        scratch.lower,
        scratch.upper,
        scratch.stamp,
        scratch.touched,
    )
    return TraceResult(out_len, out_kind, out_ix, out_iy, cells, ex, lo, up, int(visited))
