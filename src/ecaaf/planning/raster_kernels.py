"""Compiled raster kernels of the planner: block maxima, square maximum filter, erosion at cells.

Each replaces a whole-raster numpy/scipy call made at every replanning step by a loop that
computes the same values (maxima and boolean tests are exact, so the results are the same
bits; tested against the numpy/scipy calls).
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray


@numba.njit(cache=True)
def block_max(h: NDArray[np.float64], nx: int, ny: int, q: int) -> NDArray[np.float64]:
    """(nx, ny) maxima of the q x q blocks of ``h``, cells beyond ``h`` counting 0 (NaN propagates).

    ``pad.reshape(nx, q, ny, q).max(axis=(1, 3))`` of the zero-padded raster, without the
    strided reduction (4 ms per replanning step).
    """
    top = np.empty((nx, ny))
    rows, cols = h.shape
    for bi in range(nx):
        for bj in range(ny):
            m = -np.inf
            for i in range(bi * q, bi * q + q):
                for j in range(bj * q, bj * q + q):
                    v = h[i, j] if i < rows and j < cols else 0.0
                    if v > m or v != v:
                        m = v
                        if v != v:
                            break
                if m != m:
                    break
            top[bi, bj] = m
    return top


@numba.njit(cache=True)
def square_max_filter(a: NDArray[np.float64], r: int) -> NDArray[np.float64]:
    """``scipy.ndimage.maximum_filter(a, size=2 r + 1, mode="constant")`` (0 beyond the edge)
    of a finite raster, as a row pass and a column pass (the max is separable)."""
    nx, ny = a.shape
    rows = np.empty((nx, ny))
    for i in range(nx):
        for j in range(ny):
            m = 0.0 if j - r < 0 or j + r >= ny else -np.inf
            for jj in range(max(j - r, 0), min(j + r + 1, ny)):
                m = max(m, a[i, jj])
            rows[i, j] = m
    out = np.empty((nx, ny))
    for i in range(nx):
        for j in range(ny):
            m = 0.0 if i - r < 0 or i + r >= nx else -np.inf
            for ii in range(max(i - r, 0), min(i + r + 1, nx)):
                m = max(m, rows[ii, j])
            out[i, j] = m
    return out


@numba.njit(cache=True)
def eroded_at(mask: NDArray[np.bool_], ix: NDArray[np.intp], iy: NDArray[np.intp]) -> NDArray[np.bool_]:
    """``binary_erosion(mask, iterations=1, border_value=1)[ix, iy]``: the cell and its four
    edge neighbours set (cells beyond the raster count as set)."""
    nx, ny = mask.shape
    out = np.empty(ix.shape[0], dtype=np.bool_)
    for n in range(ix.shape[0]):
        i, j = ix[n], iy[n]
        ok = mask[i, j]
        if ok and i > 0:
            ok = mask[i - 1, j]
        if ok and i < nx - 1:
            ok = mask[i + 1, j]
        if ok and j > 0:
            ok = mask[i, j - 1]
        if ok and j < ny - 1:
            ok = mask[i, j + 1]
        out[n] = ok
    return out
