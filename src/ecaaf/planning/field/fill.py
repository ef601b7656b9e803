"""The time-to-go field's values in blocked cells: walls that rise from every free cell next to them.

Fast marching gives ``T`` on the reached cells only; a blocked cell takes the time of its nearest
reached cell plus the distance to it at the fill speed (:func:`ecaaf.planning.field.compute_time_to_go`),
so that the trilinear interpolant stays finite and rises into walls. The nearest reached cell may
lie on the wall's *far* side, where ``T`` is lower (a mapped face with unknown, assumed-free
space behind it, or a street beyond a thin block): the wall then sits below the free cells on
the UAV's side, the interpolant descends into it, and the MPC's cones and warm start are pulled
against the wall, where the UAV parks (campaign Baseline missions stalled this way at the start,
next to the first wall they mapped). :func:`raise_pits` lifts each blocked cell next to reached
ones to rise from every one of them at the fill speed, so that in each grid cell the lowest
corner is a reached one: the interpolant never leads from free space towards a wall.

Lifting only the cells that lay *below* their highest reached neighbour was not enough: a cell
just above it kept its low far-side value, a pit relative to the walls round it. In a street
slot narrower than two field cells (seed 1 test 19, ECAAF: a UAV at 32.7 m between a 150 m
wall and a block mapped up to 26 m) the UAV's field cell had one reached corner (T = 22.0 s)
and a blocked one filled from the street two cells west (22.5 s), below the other blocked
corners (23.7 s, 24.4 s): ``-grad T`` pointed down and into the wall, the descent and the
MPC's cones zigzagged against its margin, and the UAV hovered there for 60 s.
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
    """``filled`` with every blocked, unreached cell raised to at least ``max over its reached
    neighbours (26-neighbourhood) of T + distance / fill_speed`` (at most ``cap_s``): a wall
    rises from each free cell next to it at the fill speed. Cells with no reached neighbour,
    and cells already that high, are unchanged. Reads the input only, so the result does not
    depend on the order of the cells."""
    nx, ny, nz = filled.shape
    out = filled.copy()
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                if reached[i, j, k] or not blocked[i, j, k]:
                    continue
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
                            lifted = max(lifted, t + d / fill_speed_mps)
                if filled[i, j, k] < lifted:
                    out[i, j, k] = max(filled[i, j, k], min(lifted, cap_s))
    return out
