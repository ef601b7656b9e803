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

Raising the cells next to free space is not enough either: the cells behind them, with no
reached neighbour, kept their nearest-cell values and could lie below the raised row, a pit
inside the wall. The coarse field blocks a street narrower than its cells with the margins
(campaign seed 0 test 1, Baseline: a 6 m corridor along the area's east edge, x 394..400,
leading north into a street at y 220..236 where the goal lies). The UAV flew up the corridor
inside blocked cells; the row next to the street was raised to rise from the street's cells in
every layer (6.15 s at (398, 222, 30)), the cell behind it kept street + 8 m at the fill speed
(2.85 s at (398, 218, 30)): a local minimum of ``T`` 2 m short of the corner, where the descent,
the cones and the plans ended, and the UAV hovered there until the stall window ran out. The
cells with no reached neighbour are therefore marched from the raised ones through the wall at
the fill speed (:func:`raise_pits`' second pass): every blocked cell has a lower neighbour, so
the descent from inside a wall always leads out of it.

The shortest way through the wall may run through matter, though, and not every blocked cell
is matter: the field closes a cell where any fine cell under it is inflated above the layer,
and over a roof by an extra clearance besides, where the gate lets the UAV fly. Campaign seed 0
test 12 (ECAAF) flew at the 50 m ceiling over a 46 m roof (inflated 49 m, closed by the 2.5 m
extra) and hovered there for 60 s, 91.7 m from its goal: the cells over the roof, with no
reached neighbour, took the way down through the block to its far face at a low layer (21.0 s),
under the street beside the roof at the ceiling (23.5 s), where the link was slow; ``-grad T``
pointed down into the roof. The cells the UAV may fly in (*flyable*: not solid, some fine cell
free at the layer's altitude) are therefore marched through flyable cells first, and the matter
next to those with no reached neighbour rises from them, before the rest is marched.

The matter behind a flyable cell next to free space must rise from it too. A block presumed
matter (unobservable cells behind a face that noisy SLAM mapped as ground; the rest of the
block unknown, hence free) whose margins the UAV was already inside: the UAV's coarse cell,
partly free at its altitude, was flyable and next to the street (27.4 s), the solid cell
behind it, with no reached neighbour, took the way through the block from its far face, where
the unknown space led straight to the goal (17.4 s). ``-grad T`` pointed into the block, and
the UAV, escaping with a 2 m margin, slid down the face to 10 m and hovered there, 58 m from
its goal. A solid cell with no reached neighbour therefore rises from every flyable neighbour
the first march valued, the ones next to free space included (a solid cell *with* a reached
neighbour does not rise from those: see :func:`_march_inside`).
"""

from __future__ import annotations

import heapq
import math

import numba
import numpy as np
from numpy.typing import NDArray

__all__ = ["raise_pits"]


def raise_pits(
    filled: NDArray[np.float64],
    reached: NDArray[np.bool_],
    blocked: NDArray[np.bool_],
    spacing: tuple[float, float, float],
    fill_speed_mps: float,
    cap_s: float,
    solid: NDArray[np.bool_] | None = None,
) -> NDArray[np.float64]:
    """``filled`` with every blocked, unreached cell raised to at least ``max over its reached
    neighbours (26-neighbourhood) of T + distance / fill_speed`` (at most ``cap_s``): a wall
    rises from each free cell next to it at the fill speed; cells already that high keep their
    value. The blocked cells with no reached neighbour then take the shortest path through the
    wall from those raised cells at the fill speed (:func:`_march_inside`), so none lies below
    all its neighbours. Reads the input only, so the result does not depend on the order of
    the cells.

    ``solid``: the cells that are matter throughout at their layer's altitude (every fine cell
    of the coarse cell inflated above it: :func:`ecaaf.planning.field.inputs.solid_layers`;
    None: none is). The other blocked cells are *flyable*: closed only by the coarse cells or
    by the field's extra clearance over roofs, where the safety gate lets the UAV fly, and the
    UAV does fly there. Their way out is marched through flyable cells first, and the matter
    next to those with no reached neighbour rises from them (:func:`_march_inside`).
    """
    no_solid = np.zeros(blocked.shape, dtype=np.bool_)
    matter = no_solid if solid is None else solid & blocked
    return _raise_pits(filled, reached, blocked, matter, spacing, fill_speed_mps, cap_s)


@numba.njit(cache=True, inline="always")
def _highest_rise(
    values: NDArray[np.float64],
    i: int,
    j: int,
    k: int,
    low: NDArray[np.bool_],
    low_extra: NDArray[np.bool_],
    use_extra: bool,
    spacing: tuple[float, float, float],
    fill_speed_mps: float,
) -> float:
    """``max of values + distance / fill_speed`` over the 26-neighbours of cell (i, j, k) in
    ``low`` (or, with ``use_extra``, in ``low_extra``); -inf when there is none."""
    nx, ny, nz = values.shape
    lifted = -math.inf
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
                if c < 0 or c >= nz or not (low[a, b, c] or (use_extra and low_extra[a, b, c])):
                    continue
                dx, dy, dz = di * spacing[0], dj * spacing[1], dk * spacing[2]
                lifted = max(
                    lifted, values[a, b, c] + math.sqrt((dx * dx + dy * dy) + dz * dz) / fill_speed_mps
                )
    return lifted


@numba.njit(cache=True)
def _raise_pits(
    filled: NDArray[np.float64],
    reached: NDArray[np.bool_],
    blocked: NDArray[np.bool_],
    solid: NDArray[np.bool_],
    spacing: tuple[float, float, float],
    fill_speed_mps: float,
    cap_s: float,
) -> NDArray[np.float64]:
    nx, ny, nz = filled.shape
    out = filled.copy()
    edge = np.zeros(filled.shape, dtype=np.bool_)  # blocked, unreached, with a reached neighbour
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                if reached[i, j, k] or not blocked[i, j, k]:
                    continue
                lifted = _highest_rise(filled, i, j, k, reached, reached, False, spacing, fill_speed_mps)
                if lifted > -math.inf:
                    edge[i, j, k] = True
                    if filled[i, j, k] < lifted:
                        out[i, j, k] = max(filled[i, j, k], min(lifted, cap_s))
    return _march_inside(out, reached, blocked, solid, edge, spacing, fill_speed_mps, cap_s)


@numba.njit(cache=True)
def _march_inside(
    out: NDArray[np.float64],
    reached: NDArray[np.bool_],
    blocked: NDArray[np.bool_],
    solid: NDArray[np.bool_],
    edge: NDArray[np.bool_],
    spacing: tuple[float, float, float],
    fill_speed_mps: float,
    cap_s: float,
) -> NDArray[np.float64]:
    """``out`` with each blocked cell that has no reached neighbour (not ``edge``) set to the
    shortest 26-neighbour path through blocked cells from an ``edge`` cell (its raised value
    fixed) at the fill speed, at most ``cap_s`` (Dijkstra; ties popped in cell order, so the
    result is deterministic). Cells that no edge cell connects to keep their value.

    The flyable cells (blocked, not ``solid``) are marched first, through flyable cells only,
    from the flyable edge cells: their way out is one the UAV can fly. The solid cells next to
    the cells so marched then rise from them (:func:`_rise_from`): where no reached cell is near
    to lead the descent, the interpolant never descends from flyable space into matter. A solid
    cell with no reached neighbour rises from the flyable edge cells next to it as well (no
    grid cell holds both it and a reached cell); a solid edge cell does not (a reached cell
    next to it leads the descent, and rising from the edge cell's max-over-neighbours value
    lifted matter above the free cells beside it). The rest (matter, and flyable cells that no flyable path joins to an
    edge) are marched last from all of these. Every cell so valued has a lower neighbour (the
    one its path came through, or the one it rose from), and each edge cell a reached one: no
    pit inside a wall. Without ``solid`` the first march is the whole one."""
    inner = blocked & ~reached & ~edge
    fly = ~solid
    out_fly = _dijkstra(out, edge & fly, inner & fly, spacing, fill_speed_mps, cap_s) | (edge & fly)
    face = _rise_from(out, out_fly & inner, edge & fly, solid, edge, spacing, fill_speed_mps, cap_s)
    _dijkstra(out, edge | out_fly | face, inner & ~out_fly & ~face, spacing, fill_speed_mps, cap_s)
    return out


@numba.njit(cache=True)
def _rise_from(
    out: NDArray[np.float64],
    low: NDArray[np.bool_],
    low_inner: NDArray[np.bool_],
    solid: NDArray[np.bool_],
    edge: NDArray[np.bool_],
    spacing: tuple[float, float, float],
    fill_speed_mps: float,
    cap_s: float,
) -> NDArray[np.bool_]:
    """Set each ``solid`` cell next to a ``low`` cell (26-neighbourhood) to ``max over those of
    T + distance / fill_speed`` (at most ``cap_s``; an ``edge`` cell keeps its value where that
    is higher), in place; the mask of the cells set. A solid cell that is not ``edge`` rises
    from its ``low_inner`` neighbours as well. Reads the ``low`` and ``low_inner`` cells only,
    which are not solid: the result does not depend on the order of the cells."""
    nx, ny, nz = out.shape
    done = np.zeros(out.shape, dtype=np.bool_)
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                if not solid[i, j, k]:
                    continue
                inner = not edge[i, j, k]
                lifted = _highest_rise(out, i, j, k, low, low_inner, inner, spacing, fill_speed_mps)
                if lifted > -math.inf:
                    done[i, j, k] = True
                    lifted = min(lifted, cap_s)
                    out[i, j, k] = max(out[i, j, k], lifted) if edge[i, j, k] else lifted
    return done


@numba.njit(cache=True)
def _dijkstra(
    out: NDArray[np.float64],
    sources: NDArray[np.bool_],
    through: NDArray[np.bool_],
    spacing: tuple[float, float, float],
    fill_speed_mps: float,
    cap_s: float,
) -> NDArray[np.bool_]:
    """Set each ``through`` cell that a 26-neighbour path through ``through`` cells connects to a
    ``sources`` cell (its value fixed) to the shortest such path at the fill speed (at most
    ``cap_s``), in place; the mask of the cells set."""
    nx, ny, nz = out.shape
    best = np.full(out.shape, math.inf)
    heap = [(0.0, 0, 0, 0)]
    heap.pop()
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                if sources[i, j, k]:
                    heap.append((out[i, j, k], i, j, k))
    heapq.heapify(heap)
    while len(heap) > 0:
        t, i, j, k = heapq.heappop(heap)
        if through[i, j, k] and t > best[i, j, k]:
            continue  # a stale entry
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
                    if c < 0 or c >= nz or not through[a, b, c]:
                        continue
                    dx, dy, dz = di * spacing[0], dj * spacing[1], dk * spacing[2]
                    nt = t + math.sqrt((dx * dx + dy * dy) + dz * dz) / fill_speed_mps
                    if nt < best[a, b, c]:
                        best[a, b, c] = nt
                        heapq.heappush(heap, (nt, a, b, c))
    done = np.zeros(out.shape, dtype=np.bool_)
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                if through[i, j, k] and best[i, j, k] < math.inf:
                    out[i, j, k] = min(best[i, j, k], cap_s)
                    done[i, j, k] = True
    return done
