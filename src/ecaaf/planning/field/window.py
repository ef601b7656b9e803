"""The time-to-go field on a window round the UAV, its edge priced by a coarse field of the area.

Why. The whole-area field costs ``O(area / xy_step^2 x layers)`` per recompute: 50 k cells on
the 400 m area, 1.25 M on 2 x 2 km (p95 0.7 s per replanning step, issue 21). The planner
reads the field near the UAV only (the MPC's stages lie within ``v_max x horizon``, its cones
``carrot_lookahead_m`` beyond), so the fine field is solved on a square window of
``planning.field.window_m`` round the UAV, and the rest of the route is priced by a *coarse*
field over the whole area (cells of ``coarse_factor`` x ``xy_step_m``, the same altitude layers):

    T_w(p) = min( T_goal(p),  min over edge cells b of  [ t_w(p -> b) + T_c(b) ] )

with ``t_w`` the fine travel time inside the window and ``T_c`` the coarse time-to-go: fast
marching from the goal (when it lies in the window) and from the window's edge cells, each
started at ``T_c`` there (:func:`compute_time_to_go`'s ``edge_source_s``). Edges on the area's
own boundary are no sources (nothing lies beyond them). ``T_w`` is the field's usual cost-to-go
inside the window, and the terminal cost the MPC reads from it is the fine time to leave the
window plus the coarse time from there.

The coarse cells' obstacles (:func:`coarse_heights_m`). A coarse cell is blocked in a layer
only when *every* fine field cell under it is (the least of their tops): the coarse field is
optimistic, as unknown space is (paper Sec. IV-C). So every path of the fine field maps to a
path of free coarse cells (each fine cell lies in a free coarse cell, neighbours in the same or
a neighbouring one): the coarse field reaches every edge cell the whole-area field reaches, and
never declares the destination unreachable where the fine one would not. The price is that a
building narrower than about two coarse cells may be invisible to it, so the coarse time-to-go
may be low by up to about one coarse cell's crossing per building passed; the fine window sees
the building as soon as it comes within the window (as it sees a building the camera maps).
The blocked layers from the fine field's rule (any inflated raster cell above the layer) then
the least over the coarse cell would block a coarse cell wherever a thin wall crossed it
instead -- closing the 11 m streets of the default city at 16 m cells.

The window (:func:`place_window`): ``window_m / xy_step_m`` cells per side, centred on the UAV,
moved in whole coarse cells (so it stays put for a while and the speed field can be reused) and
shifted to stay inside the area; a window at least the area's size is the whole grid, and the
planner then solves the whole-area field exactly as without a window.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ecaaf.errors import InputError
from ecaaf.planning.belief import FloatArray, PlannerBelief
from ecaaf.planning.field.grid import FieldGrid
from ecaaf.planning.field.inputs import block_max, cached_blocked_layers
from ecaaf.planning.field.timetogo import TimeToGoField, compute_time_to_go

__all__ = [
    "FieldWindow",
    "coarse_grid",
    "coarse_heights_m",
    "compute_coarse_time_to_go",
    "compute_windowed_time_to_go",
    "edge_sources_s",
    "place_window",
    "window_blocked_layers",
]


@dataclass(frozen=True)
class FieldWindow:
    """Cells ``[i0, i0 + nx) x [j0, j0 + ny)`` (all layers) of the whole-area field grid."""

    i0: int
    j0: int
    nx: int
    ny: int

    def covers(self, grid: FieldGrid) -> bool:
        """Whether the window is the whole grid."""
        return (self.i0, self.j0, self.nx, self.ny) == (0, 0, grid.x_m.size, grid.y_m.size)

    def grid(self, grid: FieldGrid) -> FieldGrid:
        """The window's own grid (the same cell centres as the whole grid's)."""
        return FieldGrid(
            grid.x_m[self.i0 : self.i0 + self.nx].copy(),
            grid.y_m[self.j0 : self.j0 + self.ny].copy(),
            grid.z_m,
            grid.xy_step_m,
            grid.z_step_m,
        )

    def raster_window(self, grid: FieldGrid, cell_m: float) -> tuple[slice, slice]:
        """The raster cells under the window (cell ``cell_m``; the field's step is a whole number of them)."""
        q = round(grid.xy_step_m / cell_m)
        return (
            slice(self.i0 * q, (self.i0 + self.nx) * q),
            slice(self.j0 * q, (self.j0 + self.ny) * q),
        )

    def contains(self, grid: FieldGrid, p_m: FloatArray, reach_m: float) -> bool:
        """Whether the square of half-side ``reach_m`` round ``p_m`` lies in the window's cells,
        except beyond the area's edges (the UAV cannot go there)."""
        s = grid.xy_step_m
        x0, x1 = self.i0 * s, (self.i0 + self.nx) * s
        y0, y1 = self.j0 * s, (self.j0 + self.ny) * s
        ok_x = (self.i0 == 0 or p_m[0] - reach_m >= x0) and (
            self.i0 + self.nx == grid.x_m.size or p_m[0] + reach_m <= x1
        )
        ok_y = (self.j0 == 0 or p_m[1] - reach_m >= y0) and (
            self.j0 + self.ny == grid.y_m.size or p_m[1] + reach_m <= y1
        )
        return bool(ok_x and ok_y)


def place_window(grid: FieldGrid, p_m: FloatArray, window_m: float, snap_cells: int = 1) -> FieldWindow:
    """The window of side ``window_m`` centred on ``p_m``: its corner on a multiple of
    ``snap_cells`` cells, shifted to lie inside the grid; the whole grid where it is at least
    as large."""
    s = grid.xy_step_m
    n = max(1, round(window_m / s))
    out = []
    for size, v in ((grid.x_m.size, p_m[0]), (grid.y_m.size, p_m[1])):
        if n >= size:
            out.append((0, size))
            continue
        i0 = snap_cells * round((v / s - 0.5 * n) / snap_cells)
        out.append((min(max(i0, 0), size - n), n))
    (i0, nx), (j0, ny) = out
    return FieldWindow(i0, j0, nx, ny)


def coarse_grid(grid: FieldGrid, factor: int) -> FieldGrid:
    """The coarse grid over the same area and altitude layers: cells of ``factor`` x ``factor``
    fine cells (the last row and column may reach beyond the fine grid)."""
    if factor < 1:
        raise InputError(f"the coarse field's factor must be a positive whole number of cells, got {factor}")
    step = factor * grid.xy_step_m
    nx, ny = -(-grid.x_m.size // factor), -(-grid.y_m.size // factor)
    return FieldGrid(
        np.asarray((np.arange(nx) + 0.5) * step, dtype=np.float64),
        np.asarray((np.arange(ny) + 0.5) * step, dtype=np.float64),
        grid.z_m,
        float(step),
        grid.z_step_m,
    )


def coarse_heights_m(
    inflated_m: FloatArray, cell_m: float, grid: FieldGrid, coarse: FieldGrid
) -> NDArray[np.float64]:
    """(ncx, ncy) the least over each coarse cell's fine field cells of their highest inflated
    raster cell: a coarse cell is blocked in a layer iff all its fine cells are (see the module
    docstring). NaN (a free fine cell) propagates."""
    q = round(grid.xy_step_m / cell_m)
    nx, ny = grid.x_m.size, grid.y_m.size
    top = block_max(np.ascontiguousarray(inflated_m, dtype=np.float64), nx, ny, q)
    k = round(coarse.xy_step_m / grid.xy_step_m)
    cx, cy = coarse.x_m.size, coarse.y_m.size
    pad = np.full((cx * k, cy * k), np.inf)
    pad[:nx, :ny] = top
    out: NDArray[np.float64] = pad.reshape(cx, k, cy, k).min(axis=(1, 3))
    return out


@dataclass(eq=False)
class _Raster:
    """A belief with another obstacle raster (``cell_m``): the window's or the coarse cells'."""

    base: PlannerBelief
    obstacle_heights_m: FloatArray
    cell_m: float

    def predicted_speed_limit_mps(self, xyz_m: FloatArray) -> FloatArray:
        return self.base.predicted_speed_limit_mps(xyz_m)

    def predicted_nlos(self, xyz_m: FloatArray) -> FloatArray:
        return self.base.predicted_nlos(xyz_m)


def compute_coarse_time_to_go(
    belief: PlannerBelief,
    goal_m: FloatArray,
    grid: FieldGrid,
    coarse: FieldGrid,
    inflated_m: FloatArray,
    cache: dict[str, Any] | None = None,
    **solve: Any,
) -> TimeToGoField:
    """The coarse field over the whole area: :func:`compute_time_to_go` on ``coarse`` with the
    obstacles of :func:`coarse_heights_m` (``inflated_m``: the belief's raster inflated by
    ``solve["margin_m"]``); ``solve``: compute_time_to_go's keywords."""
    tops = coarse_heights_m(inflated_m, belief.cell_m, grid, coarse)
    rastered = _Raster(belief, tops, coarse.xy_step_m)
    return compute_time_to_go(rastered, goal_m, coarse, cache=cache, inflated_m=tops, **solve)


def edge_sources_s(window: FieldWindow, grid: FieldGrid, coarse_field: TimeToGoField) -> FloatArray:
    """On the window's grid: the coarse time-to-go at the cells of the window's edges that lie
    inside the area (inf elsewhere), where the coarse cell under it is reached by the coarse
    field or blocked in it (a blocked coarse cell carries its fill, a finite overestimate)."""
    wg = window.grid(grid)
    out = np.full(wg.shape, np.inf)
    ring = np.zeros(wg.shape, dtype=bool)
    if window.i0 > 0:
        ring[0] = True
    if window.i0 + window.nx < grid.x_m.size:
        ring[-1] = True
    if window.j0 > 0:
        ring[:, 0] = True
    if window.j0 + window.ny < grid.y_m.size:
        ring[:, -1] = True
    if not ring.any():
        return out
    idx = np.nonzero(ring)
    pts = np.stack([wg.x_m[idx[0]], wg.y_m[idx[1]], wg.z_m[idx[2]]], axis=-1)
    value, _ = coarse_field.query(pts)
    i, j, l = coarse_field.cell_index(pts)
    usable = coarse_field.reached[i, j, l] | (
        coarse_field.blocked[i, j, l] & (value < coarse_field.unreachable_time_s)
    )
    out[idx] = np.where(usable, value, np.inf)
    return out


def compute_windowed_time_to_go(
    belief: PlannerBelief,
    goal_m: FloatArray,
    grid: FieldGrid,
    window: FieldWindow,
    inflated_m: FloatArray,
    coarse_field: TimeToGoField | None,
    cache: dict[str, Any] | None = None,
    **solve: Any,
) -> TimeToGoField:
    """``T_w`` on the window (module docstring): the fine field on the window's grid from the
    goal and the window's edges priced by ``coarse_field``; ``inflated_m``: the whole raster
    inflated by ``solve["margin_m"]``. A window that is the whole grid is the whole-area field
    (no edge sources; ``coarse_field`` is not read)."""
    if window.covers(grid):
        return compute_time_to_go(belief, goal_m, grid, cache=cache, inflated_m=inflated_m, **solve)
    if coarse_field is None:
        raise InputError("a field window smaller than the area needs the coarse field of the area")
    rows, cols = window.raster_window(grid, belief.cell_m)
    part = np.ascontiguousarray(np.asarray(inflated_m)[rows, cols])
    # The window's inflated raster is its own obstacle raster: the blocked layers' cache is
    # keyed by it (the lower bounds' slice would miss inflation from just beyond the window).
    rastered = _Raster(belief, part, belief.cell_m)
    edges = edge_sources_s(window, grid, coarse_field)
    return compute_time_to_go(
        rastered,
        goal_m,
        window.grid(grid),
        cache=cache,
        inflated_m=part,
        edge_source_s=edges,
        **solve,
    )


def window_blocked_layers(
    cache: dict[str, Any],
    belief: PlannerBelief,
    grid: FieldGrid,
    window: FieldWindow,
    inflated_m: FloatArray,
    margin_m: float,
    vertical_extra_m: float = 0.0,
) -> NDArray[np.bool_]:
    """The window's blocked layers, from the same cache entry :func:`compute_windowed_time_to_go`
    fills (``inflated_m``: the whole raster inflated by ``margin_m``)."""
    rows, cols = window.raster_window(grid, belief.cell_m)
    part = np.ascontiguousarray(np.asarray(inflated_m)[rows, cols])
    rastered = _Raster(belief, part, belief.cell_m)
    return cached_blocked_layers(cache, rastered, margin_m, window.grid(grid), part, vertical_extra_m)
