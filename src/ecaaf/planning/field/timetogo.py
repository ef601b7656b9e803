"""Time-to-go field: minimum time to the destination from every point of the belief.

Formulation. On the flight volume ``[0, Lx] x [0, Ly] x [z_min, z_max]`` the time-to-go ``T``
is the viscosity solution of the eikonal equation

    |grad T(p)| * s(p) = 1   outside obstacles,   T = |p - g| / s(g) on the ball |p - g| <= r_g,

with ``s(p)`` the belief's predicted speed limit clipped to ``[speed_floor_mps, v_max]``
(a zero speed would make a cell a wall; the floor keeps ``T`` finite where the link is lost
but the local SLAM still allows slow flight), divided by ``1 + w n(p)`` when the NLoS weight
``w = PlanningConfig.nlos_weight`` is given (``n`` = the belief's predicted NLoS, in [0, 1]).

Why the weight. The MPC minimises ``T(p_N) + w * (predicted NLoS time inside the horizon)``
(:mod:`ecaaf.planning.mpc`). With a time-only ``T`` the NLoS that every route to the goal
must cross was charged only while it lay inside the horizon: hovering in LoS before it looked
cheaper than entering it, solve after solve, and the UAV hung back until the stall window ran
out. With slowness ``(1 + w n) / s``, ``T``
is the cost-to-go of the MPC's own objective (time + w x NLoS time, in seconds): a route's
NLoS is charged whether it lies inside the horizon or beyond, and hanging back only adds
time. A detour into LoS is still preferred whenever it saves more than it costs. Obstacles are the known buildings (lower bounds)
inflated by ``PlanningConfig.safety_margin_m`` (see :mod:`ecaaf.planning.raster`); unknown cells
are free (optimistic; the field is recomputed at every replanning step as the map grows).

Discretisation (the choice, documented). A 3D grid of altitude layers solved by second-order
fast marching (:mod:`ecaaf.planning.field.fastmarch`, compiled; scikit-fmm's ``travel_time`` is the
selectable reference, ``PlanningConfig.field_solver``): horizontal step ``xy_step_m`` (default
4 m, 100 x 100 on the 400 m area), layers every ``z_step_m`` (default 10 m: 10, 20, ..., 50 m)
between the UAV's altitude bounds. The layers are connected by the eikonal itself: the stencil
couples vertical neighbours with spacing ``z_step_m``, so climbing over a building costs its true
3D path time. A coarse cell is blocked in a layer when any of its fine cells is inflated above
the layer's altitude (conservative). Cells within ``r_g`` of the goal stay open so that a goal
next to a wall remains reachable at this resolution; they -- and, where the march speed round the
goal is uniform, the free cells within three cells that see it in a straight line -- are the
march's sources, with their exact times (fast marching is least accurate next to a point
source). Blocked layers and the nearest-free transform are cached while the obstacle raster is
unchanged; ``python -m benchmarks planning`` times a field with both solvers side by side.

Accuracy (tested, empty world, constant speed): ``T * speed`` equals the distance to the goal
within 2 m anywhere (1.76 m measured, worst a layer or two off the goal's altitude), within 2 %
in the goal's layer beyond two cells and within 1 % beyond 120 m (scikit-fmm, seeded by a zero
contour round the goal: 4.1 m, 3.6 %, 0.9 %). Around obstacles the coarse blocking adds up to
one coarse cell per corner of detour.

Queries: trilinear interpolation with the point clamped into the grid of cell centres (no
extrapolation beyond the grid's edge). Blocked cells carry the time of their nearest free cell
plus the distance to it at half the maximum speed, so the interpolant rises smoothly into walls instead
of jumping to infinity; since that nearest cell may lie on the wall's far side, where T is lower,
each blocked cell is then raised to rise from every free neighbour at that speed
(:mod:`ecaaf.planning.field.fill`): in each grid cell the lowest corner is a free one, and the
interpolant never descends from free space into a wall. The cells inside a wall (no free
neighbour) then take the shortest way through it from those raised cells at that speed, so that
none is a pit: the descent from a UAV inside blocked cells (a corridor the field's cells close)
always leads out. Blocked cells the UAV may fly in (part of the cell free at the layer's
altitude, or a roof closed only by the extra clearance) take their way out through such cells,
not through the matter below them, and that matter rises from them.
Cells that fast marching cannot reach get ``unreachable_time_s``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import skfmm
from numpy.typing import NDArray

from ecaaf.errors import InputError
from ecaaf.planning.belief import FloatArray, PlannerBelief
from ecaaf.planning.field import fastmarch, queries
from ecaaf.planning.field.edt import feature_transform_edt
from ecaaf.planning.field.fill import raise_pits
from ecaaf.planning.field.grid import FieldGrid, nearest_cell
from ecaaf.planning.field.inputs import cached_blocked_layers, cached_solid_layers, seen_from_goal

FIELD_SOLVERS = ("fmm", "skfmm")
SOURCE_CELLS = 3  # the "fmm" solver's exact-time sources reach this many xy cells from the goal
SOURCE_SPEED_TOLERANCE = 0.02  # ... where the march speed varies by at most this fraction there

__all__ = ["FIELD_SOLVERS", "TimeToGoField", "compute_time_to_go"]


@dataclass(frozen=True)
class TimeToGoField:
    """``T`` on a :class:`FieldGrid`, with the mask of cells fast marching reached."""

    grid: FieldGrid
    goal_m: FloatArray
    time_s: FloatArray  # (nx, ny, nz), finite everywhere (blocked/unreachable cells filled)
    blocked: NDArray[np.bool_]  # (nx, ny, nz) inflated obstacle in that layer
    reached: NDArray[np.bool_]  # (nx, ny, nz) free and connected to the goal
    unreachable_time_s: float
    speed_mps: FloatArray | None = None  # (nx, ny, nz) the clipped speed field it was solved with
    nlos_prob: FloatArray | None = None  # (nx, ny, nz) predicted NLoS it was charged with (w > 0)
    #: Radius of the goal ball, m: within it ``T`` is the exact cone ``|p - g| / v_goal`` (the
    #: march's sources), so a descent that enters it with the goal in sight ends at the goal.
    goal_radius_m: float = 0.0

    def speed_at(self, xyz_m: FloatArray) -> FloatArray:
        """The field's speed at the nearest cell of points (..., 3) (cheap; for warm starts)."""
        if self.speed_mps is None:
            raise ValueError("this field was built without its speed array")
        i, j, l = self.cell_index(xyz_m)
        return np.asarray(self.speed_mps[i, j, l], dtype=float)

    def query(self, xyz_m: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Trilinear ``T`` and its gradient (s, s/m) at points (..., 3), clamped into the grid."""
        p = np.asarray(xyz_m, dtype=np.float64)
        lo, hi, st = self._axes()
        flat = np.ascontiguousarray(p.reshape(-1, 3))
        val, grad = queries.query_points(
            np.ascontiguousarray(self.time_s, dtype=np.float64), lo, hi, st, flat
        )
        return val.reshape(p.shape[:-1]), grad.reshape(p.shape)

    def _axes(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(first centre, last centre, step) per axis, as the compiled kernels take them."""
        ax = (self.grid.x_m, self.grid.y_m, self.grid.z_m)
        return (
            np.array([a[0] for a in ax], dtype=np.float64),
            np.array([a[-1] for a in ax], dtype=np.float64),
            np.array([a[1] - a[0] for a in ax], dtype=np.float64),
        )

    def descent_path(self, xyz_m: FloatArray, length_m: float, step_m: float) -> FloatArray:
        """Points (k, 3) along ``-grad T`` from a point, ``step_m`` apart, up to ``length_m``.

        Compiled (:func:`ecaaf.planning.field.queries.descent_path`, same bits as
        :func:`~ecaaf.planning.field.queries.descent_path_py`); the Python loop decides when the distance to the goal is
        within 1e-9 of ``step_m``, since ``math.dist`` may round differently from the kernel's
        ``sqrt`` there.
        """
        lo, hi, st = self._axes()
        n_steps = max(1, round(length_m / step_m))
        p0 = np.asarray(xyz_m, dtype=np.float64).reshape(3)
        out = queries.descent_path(
            np.ascontiguousarray(self.time_s, dtype=np.float64), lo, hi, st, p0, self.goal_m, n_steps, step_m
        )
        d = np.linalg.norm(out - self.goal_m, axis=1)
        if bool(np.any(np.abs(d - step_m) <= 1e-9 * max(step_m, 1.0))):
            return queries.descent_path_py(self.time_s, self.grid, self.goal_m, p0, n_steps, step_m)
        return out

    def cell_index(self, xyz_m: FloatArray) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]]:
        """Nearest cell (i, j, l) of points (..., 3)."""
        return nearest_cell(self.grid, xyz_m)

    def is_reachable(self, xyz_m: FloatArray, cells: int = 1) -> bool:
        """True when a free cell connected to the goal lies within ``cells`` cells of the point."""
        g = self.grid
        p = np.asarray(xyz_m, dtype=float).reshape(3)
        # The neighbourhood is a box of whole rows, columns and layers: read only those cells.
        ix = np.flatnonzero(np.abs(g.x_m - p[0]) <= cells * g.xy_step_m)
        iy = np.flatnonzero(np.abs(g.y_m - p[1]) <= cells * g.xy_step_m)
        il = np.flatnonzero(np.abs(g.z_m - p[2]) <= g.z_step_m)
        return bool(self.reached[np.ix_(ix, iy, il)].any())

    def carrots(
        self,
        points_m: FloatArray,
        lookahead_m: float,
        step_m: float,
        speed_bounds_mps: tuple[float, float],
        sight: tuple[FloatArray, float] | None = None,
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Local cone models of ``T`` for the MPC: ``T(p) ~ T(a) + |p - a| / s`` near each point.

        From every point (n, 3) follow ``-grad T`` for ``lookahead_m`` (steps of ``step_m``; stop
        within a step of the goal, or inside the goal ball with the goal in sight: the carrot is
        then the goal itself). ``a`` = where the descent ends, ``s`` = the straight distance to
        it / the time saved (clipped to ``speed_bounds_mps``), so that the cone is exact at the
        point and at its apex (the secant of ``T``) and convex everywhere, unlike the grid
        interpolant (piecewise linear: IPOPT stalls on its kinks). The walked length in place of
        the distance underestimated ``T`` at the point wherever the walk was longer than the
        chord: above a goal the descent zigzags across the valley of the trilinear ``T`` of the
        10 m layers, the cone at a UAV hovering 20 m above its goal said 2.6 s instead of
        4.7 s, and the descent through NLoS did not seem worth it. A point already within a
        step of the goal gets the steepest cone (``speed_bounds_mps[0]``): the plan's end stays
        at the goal.

        ``sight = (inflated raster, cell_m)``: each carrot is the farthest descent point (at
        least the first step) whose straight segment from its start avoids the inflated
        obstacles (:func:`ecaaf.planning.raster.segments_clear`): the cone pulls straight at
        its apex, so an apex round a corner pulled the MPC into the wall, where it parked at a
        local minimum. The walk is compiled
        (:func:`ecaaf.planning.field.queries.carrots`; same bits as the vectorised formula).
        """
        lo, hi, st = self._axes()
        pts = np.ascontiguousarray(np.asarray(points_m, dtype=np.float64).reshape(-1, 3))
        infl, cell_m = (np.zeros((1, 1)), 1.0) if sight is None else sight
        p, length, t_start = queries.carrots(
            np.ascontiguousarray(self.time_s, dtype=np.float64),
            lo,
            hi,
            st,
            pts,
            self.goal_m,
            max(1, round(lookahead_m / step_m)),
            float(step_m),
            np.ascontiguousarray(infl, dtype=np.float64),
            float(cell_m),
            sight is not None,
            float(self.goal_radius_m),
        )
        at_goal = np.linalg.norm(p - self.goal_m, axis=1) <= step_m
        p[at_goal] = self.goal_m
        t_end = np.where(at_goal, 0.0, self.query(p)[0])
        saved = t_start - t_end
        lo_s, hi_s = speed_bounds_mps
        chord = np.linalg.norm(p - self.grid.clamp(pts), axis=1)
        s = np.where(saved > 1e-6, chord / np.maximum(saved, 1e-6), hi_s)
        # A stage already at the goal keeps the steepest cone: the plan's end stays there.
        s = np.where(at_goal & (length == 0.0), lo_s, s)
        return p, t_end, np.clip(s, lo_s, hi_s)


def compute_time_to_go(
    belief: PlannerBelief,
    goal_m: FloatArray,
    grid: FieldGrid,
    margin_m: float,
    max_speed_mps: float,
    speed_floor_mps: float = 0.5,
    cache: dict[str, Any] | None = None,
    inflated_m: FloatArray | None = None,
    vertical_extra_m: float = 0.0,
    speed_mps: FloatArray | None = None,
    nlos_weight: float = 0.0,
    nlos_prob: FloatArray | None = None,
    solver: str = "fmm",
    edge_source_s: FloatArray | None = None,
) -> TimeToGoField:
    """Solve the eikonal equation above on ``grid`` for the belief and the goal.

    ``solver``: ``"fmm"`` (default; compiled second-order fast marching,
    :mod:`ecaaf.planning.field.fastmarch`, ~2x faster) or ``"skfmm"`` (scikit-fmm's
    ``travel_time`` from the goal ball's zero contour, the reference).

    ``speed_mps``: a speed field (clipped, on ``grid``) to reuse instead of querying the belief
    at every cell (the query is about half the cost; the planner reuses it when only the
    obstacles changed). ``nlos_weight`` > 0 makes ``T`` the cost-to-go of the MPC's objective
    (slowness ``(1 + w n) / s``, see the module docstring); ``nlos_prob`` is the predicted NLoS
    on ``grid`` to reuse with ``speed_mps`` (queried from the belief when None).

    ``cache`` (a dict the caller keeps between replanning steps) reuses the blocked layers and
    the nearest-free-cell transform while the obstacle raster is unchanged (~17 ms of ~45 ms),
    and the whole field while its inputs (blocked layers, clipped speeds, goal) are unchanged:
    fast marching is deterministic, so that is the field it would compute again (GlobeMap's
    periodic refresh found the same inputs 29 times out of 30 in the case study).

    ``edge_source_s`` (``"fmm"`` only): further sources on ``grid``, their times (inf
    elsewhere): a window's edge cells with the coarse field's time-to-go
    (:mod:`ecaaf.planning.field.window`); ``T`` is then the least over them and the goal of the
    time to the source plus its time. A goal outside the grid's cells is then no source.
    """
    goal = np.asarray(goal_m, dtype=float).reshape(3)
    cache = {} if cache is None else cache
    cache["computed"] = True
    blocked = cached_blocked_layers(cache, belief, margin_m, grid, inflated_m, vertical_extra_m)
    version = cache["blocked_version"]
    # Cell centres and their distances to the goal: fixed for a mission, so kept in the cache.
    geometry_key = (goal.tobytes(), grid.x_m.tobytes(), grid.y_m.tobytes(), grid.z_m.tobytes())
    if cache.get("geometry_key") != geometry_key:
        centres_m = grid.centres_m()
        centres_m.flags.writeable = False  # shared by every field of the mission
        cache["geometry_key"] = geometry_key
        cache["geometry"] = (centres_m, np.linalg.norm(centres_m - goal, axis=-1))
    centres, dist = cache["geometry"]
    speed = np.asarray(
        belief.predicted_speed_limit_mps(centres) if speed_mps is None else speed_mps, dtype=float
    )
    if speed.shape != blocked.shape:
        raise InputError(f"predicted_speed_limit_mps returned shape {speed.shape}, expected {blocked.shape}")
    speed = np.clip(np.nan_to_num(speed, nan=speed_floor_mps), speed_floor_mps, max_speed_mps)
    nlos = None
    march = speed
    if nlos_weight > 0:
        nlos = np.asarray(belief.predicted_nlos(centres) if nlos_prob is None else nlos_prob, dtype=float)
        if nlos.shape != blocked.shape:
            raise InputError(f"predicted_nlos returned shape {nlos.shape}, expected {blocked.shape}")
        nlos = np.clip(np.nan_to_num(nlos, nan=1.0), 0.0, 1.0)
        # Cost per metre = (1 + w n) / s: the march speed is the speed over that factor.
        march = speed / (1.0 + nlos_weight * nlos)
    field_key = (
        version,
        float(nlos_weight),
        goal.tobytes(),
        solver,
        float(max_speed_mps),
        float(speed_floor_mps),
        grid.shape,
        float(grid.x_m[0]),
        float(grid.y_m[0]),
        None if edge_source_s is None else np.asarray(edge_source_s, dtype=np.float64).tobytes(),
    )
    if cache.get("field_key") == field_key and _same_inputs(cache["field"], speed, nlos):
        field: TimeToGoField = cache["field"]
        return field
    # Goal ball radius: large enough that the zero contour is resolved on the coarse grid.
    r_goal = 0.75 * max(grid.xy_step_m, grid.z_step_m)
    phi = dist - r_goal
    inside = phi <= 0
    goal_source = edge_source_s is None or _in_cells(grid, goal)
    if not goal_source:
        inside[...] = False
    elif not inside.any():
        nearest = np.unravel_index(np.argmin(dist), dist.shape)
        inside[nearest] = True
        r_goal = float(dist[nearest]) + 1e-6
        phi = dist - r_goal
    mask = blocked & ~inside
    v_goal = float(march[np.unravel_index(np.argmin(dist), dist.shape)])
    spacing = (grid.xy_step_m, grid.xy_step_m, grid.z_step_m)
    if solver == "fmm":
        # Sources with their exact time: the goal ball, and -- where the march speed is uniform
        # round the goal, so that dist / v_goal is the exact solution -- the free cells within
        # SOURCE_CELLS cells that see the goal in a straight line (fast marching is least
        # accurate next to a point source: 4.4 % error two cells out in an empty world with the
        # ball alone, 1.5 % with these). Not where the speed varies: seeds at a slow goal's
        # dist / v_goal stood above the times marched round them through faster cells, a ridge
        # the UAV hovered at for 60 s, 12.5 m from its goal (a campaign mission of
        # examples/custom_strategy.py).
        radius = SOURCE_CELLS * grid.xy_step_m
        near = (dist <= radius) & ~mask
        source = inside
        if goal_source and float(np.ptp(march[near])) <= SOURCE_SPEED_TOLERANCE * v_goal:
            source = inside | seen_from_goal(grid, goal, mask, dist, radius)
        start = np.where(source, dist / v_goal, np.inf)
        if edge_source_s is not None:
            start = np.minimum(start, edge_source_s)
        tt = fastmarch.travel_time(start, march, mask, spacing, order=2)
    elif edge_source_s is not None:
        raise InputError(f"edge sources need the 'fmm' time-to-go solver, not {solver!r}")
    elif solver == "skfmm":
        try:
            t = skfmm.travel_time(np.ma.MaskedArray(phi, mask), march, dx=list(spacing), order=2)
            tt = np.ma.filled(t, np.inf).astype(float)
        except ValueError:  # no zero contour: the goal ball is enclosed by blocked cells
            tt = np.full(phi.shape, np.inf)
        tt = np.where(inside, dist / v_goal, tt + r_goal / v_goal)
    else:
        raise InputError(f"unknown time-to-go solver {solver!r}; choose one of {FIELD_SOLVERS}")
    reached = np.isfinite(tt) & ~mask
    finite_max = float(tt[reached].max()) if reached.any() else 0.0
    unreachable = 2.0 * finite_max + 1000.0
    # Fill blocked cells from the nearest reached cell (+ distance at the floor speed).
    if reached.all():
        filled = tt
    else:
        edt_key = reached.tobytes()
        if cache.get("edt_key") != edt_key:
            cache["edt_key"] = edt_key
            # scipy's distance_transform_edt(..., return_indices=True), compiled: same bits, ~4x faster
            cache["edt"] = feature_transform_edt(~reached, (grid.xy_step_m, grid.xy_step_m, grid.z_step_m))
        dist_cells, (ii, jj, ll) = cache["edt"]
        # Half the maximum speed, not the floor: at 0.5 m/s the fill made a blocked layer under a
        # roof a 2 s/m slope that swamped the horizontal gradient, and -grad T bounced between
        # layers over the roof instead of crossing it (the UAV parked over the roof).
        fill_speed = max(0.5 * max_speed_mps, speed_floor_mps)
        filled = np.where(reached, tt, np.minimum(tt[ii, jj, ll] + dist_cells / fill_speed, unreachable))
        # Free cells cut off from the goal are unreachable, not near-reachable.
        filled = np.where(~reached & ~mask, unreachable, filled)
        if not reached.any():
            filled = np.full(tt.shape, unreachable)
        else:
            # A wall whose nearest reached cell lies on its far side, where T is lower, would sit
            # below the free cells on this side: make it rise from each of them, and the blocked
            # cells the UAV may fly in lead out through such cells, not through matter (see fill).
            solid = cached_solid_layers(cache, belief, margin_m, grid, inflated_m)
            filled = raise_pits(filled, reached, mask, spacing, fill_speed, unreachable, solid)
    field = TimeToGoField(grid, goal, filled, blocked, reached, unreachable, speed, nlos, r_goal)
    cache["field_key"], cache["field"] = field_key, field
    return field


def _in_cells(grid: FieldGrid, p_m: FloatArray) -> bool:
    """Whether a point lies in the footprint of the grid's cells (half a step round the centres)."""
    return all(
        ax[0] - 0.5 * step <= v <= ax[-1] + 0.5 * step
        for ax, step, v in (
            (grid.x_m, grid.xy_step_m, p_m[0]),
            (grid.y_m, grid.xy_step_m, p_m[1]),
            (grid.z_m, grid.z_step_m, p_m[2]),
        )
    )


def _same_inputs(field: TimeToGoField, speed: FloatArray, nlos: FloatArray | None) -> bool:
    """Whether a cached field was solved with these clipped speeds and NLoS (a memcmp each)."""
    if field.speed_mps is None or not np.array_equal(field.speed_mps, speed):
        return False
    if nlos is None or field.nlos_prob is None:
        return nlos is None and field.nlos_prob is None
    return bool(np.array_equal(field.nlos_prob, nlos))
