"""The time-to-go field's values in blocked cells: walls that rise from every free cell next to them.

Fast marching gives ``T`` on the reached cells only; a blocked cell takes the time of its nearest
reached cell plus the distance to it at the fill speed (:func:`ecaaf.planning.field.compute_time_to_go`),
so that the trilinear interpolant stays finite and rises into walls. The nearest reached cell may
lie on the wall's *far* side, where ``T`` is lower (a mapped face with unknown, assumed-free
space behind it, or a street beyond a thin block): the wall then sits below the free cells on
the UAV's side, the interpolant descends into it, and the MPC's cones and warm start are pulled
against the wall, where the UAV parks (campaign Baseline missions stalled this way at the start,
next to the first wall they mapped). :func:`raise_pits` lifts each such cell to rise from all its
reached neighbours.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

__all__ = ["raise_pits"]


@numba.njit(cache=True)
def raise_pits(
    filled: NDArray[np.float64],
    reached: NDArray[np.bool_],
    blocked: NDArray[np.bool_],
    spacing: tuple[float, float, float],
    fill_speed_mps: float,
    cap_s: float,
) -> NDArray[np.float64]:
    """``filled`` with every blocked, unreached cell that lies below one of its reached
    neighbours (26-neighbourhood) raised to ``max over those neighbours of T + distance /
    fill_speed`` (at most ``cap_s``); other cells unchanged. Reads the input only, so the
    result does not depend on the order of the cells."""
    nx, ny, nz = filled.shape
    out = filled.copy()
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                if reached[i, j, k] or not blocked[i, j, k]:
                    continue
                highest = -math.inf  # the highest reached neighbour's T
                lifted = -math.inf  # max over reached neighbours of T + distance / fill speed
                for di in range(-1, 2):
                    a = i + di
                    if a < 0 or a >= nx:
                        continue
                    for dj in range(-1, 2):
                        b = j + dj
                        if b < 0 or b >= ny:
                            continue
                        for dk in range(-1, 2):
                            c = k + dk
                            if c < 0 or c >= nz or not reached[a, b, c]:
                                continue
                            t = filled[a, b, c]
                            dx, dy, dz = di * spacing[0], dj * spacing[1], dk * spacing[2]
                            d = math.sqrt((dx * dx + dy * dy) + dz * dz)
                            highest = max(highest, t)
                            lifted = max(lifted, t + d / fill_speed_mps)
                if filled[i, j, k] < highest:
                    out[i, j, k] = min(lifted, cap_s)
    return out
