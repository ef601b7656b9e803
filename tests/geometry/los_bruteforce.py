"""Independent brute-force LoS by dense sampling (tests only).

Applies the blocking rule of :mod:`ecaaf.geometry.los` point by point: a sample (x, y, z)
blocks iff z < the lowest roof over all cells whose closed square contains (x, y) (bare ground
outside the raster). Sampling can miss a thin penetration, never invent one: every sample is a
real point of the segment.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def h_low(
    H: NDArray[np.float64], c: float, x: NDArray[np.float64], y: NDArray[np.float64]
) -> NDArray[np.float64]:
    nx, ny = H.shape
    fx, fy = x / c, y / c
    ix, iy = np.floor(fx).astype(np.int64), np.floor(fy).astype(np.int64)
    on_x, on_y = ix == fx, iy == fy
    out = np.full(x.shape, np.inf)
    for ox in (0, -1):
        for oy in (0, -1):
            use = np.ones(x.shape, dtype=bool)
            if ox:
                use &= on_x
            if oy:
                use &= on_y
            i, j = ix + ox, iy + oy
            inside = (i >= 0) & (j >= 0) & (i < nx) & (j < ny)
            hv = np.where(inside, H[np.clip(i, 0, nx - 1), np.clip(j, 0, ny - 1)], 0.0)
            out = np.where(use, np.minimum(out, hv), out)
    return out


def blocked(
    H: NDArray[np.float64], c: float, p0: NDArray[np.float64], p1: NDArray[np.float64], n: int
) -> NDArray[np.bool_]:
    """Per segment: does any of n midpoint samples (plus both endpoints) lie below H_low?"""
    p0 = np.asarray(p0, dtype=float).reshape(-1, 3)
    p1 = np.asarray(p1, dtype=float).reshape(-1, 3)
    out = np.zeros(p0.shape[0], dtype=bool)
    t = np.concatenate([[0.0], (np.arange(n) + 0.5) / n])
    chunk = max(1, 2_000_000 // t.size)
    for s in range(0, p0.shape[0], chunk):
        a, b = p0[s : s + chunk, None, :], p1[s : s + chunk, None, :]
        d = b - a
        x = a[..., 0] + t * d[..., 0]
        y = a[..., 1] + t * d[..., 1]
        z = a[..., 2] + t * d[..., 2]
        hit = (z < h_low(H, c, x, y)).any(axis=1)
        hit |= b[:, 0, 2] < h_low(H, c, b[:, 0, 0], b[:, 0, 1])  # the far endpoint exactly
        out[s : s + chunk] = hit
    return out


def states(
    lower: NDArray[np.float64],
    upper: NDArray[np.float64],
    c: float,
    p0: NDArray[np.float64],
    p1: NDArray[np.float64],
    n: int,
) -> NDArray[np.int8]:
    bl = blocked(lower, c, p0, p1, n)
    bu = blocked(upper, c, p0, p1, n)
    return np.where(bl, 2, np.where(bu, 1, 0)).astype(np.int8)
