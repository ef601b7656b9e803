"""The planner's field cache: this step's belief, its obstacles and its time-to-go field.

:class:`FieldCache` keeps what one replanning step hands to the next:

- the *step belief* (:class:`StepBelief`): the belief's cautious raster near the UAV and
  wherever it has been, the optimistic lower bounds beyond, presumed unobservable cells as walls
  (:meth:`FieldCache.step_belief`);
- the inflated raster and the building boxes near the UAV, cached while the raster is unchanged
  (:meth:`FieldCache.obstacles`);
- the time-to-go field, reused between replans unless it is stale (:meth:`FieldCache.update`),
  and the field on the proven lower bounds alone (:meth:`FieldCache.optimistic_field`); on an
  area larger than ``planning.field.window_m`` the field of the window round the UAV and the
  coarse field of the area that prices its edge (:mod:`ecaaf.planning.field.window`);
- unknown cells the UAV keeps waiting at, presumed matter (:meth:`FieldCache.presume_unobservable`).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ecaaf.config import PlanningConfig, UavConfig
from ecaaf.planning.belief import PlannerBelief
from ecaaf.planning.field import FieldGrid, TimeToGoField, cached_blocked_layers, compute_time_to_go
from ecaaf.planning.field.window import (
    FieldWindow,
    coarse_grid,
    compute_coarse_time_to_go,
    compute_windowed_time_to_go,
    place_window,
    window_blocked_layers,
)
from ecaaf.planning.raster import (
    FloatArray,
    changed_box,
    inflated_heights_m,
    margin_cells,
    refreshed_locally,
    reinflated_heights_m,
)
from ecaaf.planning.safety import building_boxes, closed_heights_m, closed_window
from ecaaf.planning.trajectory import Plan

__all__ = ["FieldCache", "StepBelief", "near_any"]


def near_any(
    mask: NDArray[np.bool_], i: NDArray[np.intp], j: NDArray[np.intp], l: NDArray[np.intp]
) -> NDArray[np.bool_]:
    """Whether ``mask`` holds a cell at or face-adjacent to each cell ``(i, j, l)``: the 3-D
    binary dilation by the 6-neighbour cross (scipy's default structure), read at those cells
    only -- a route of ~100 cells instead of dilating the whole 50 k-cell grid."""
    hit = mask[i, j, l].copy()
    for axis, idx in enumerate((i, j, l)):
        for step in (-1, 1):
            q = idx + step
            ok = (q >= 0) & (q < mask.shape[axis])
            qq = np.where(ok, q, idx)
            cells = [i, j, l]
            cells[axis] = qq
            hit |= ok & mask[cells[0], cells[1], cells[2]]
    return hit


@dataclass(eq=False)
class StepBelief:
    """A belief with this step's obstacle raster; everything else from the strategy (``base``)."""

    base: PlannerBelief
    obstacle_heights_m: FloatArray

    @property
    def cell_m(self) -> float:
        return self.base.cell_m

    @property
    def observed_mask(self) -> object:
        return getattr(self.base, "observed_mask", None)

    def predicted_speed_limit_mps(self, xyz_m: FloatArray) -> FloatArray:
        return self.base.predicted_speed_limit_mps(xyz_m)

    def predicted_nlos(self, xyz_m: FloatArray) -> FloatArray:
        return self.base.predicted_nlos(xyz_m)


@dataclass(eq=False)
class _Obstacles:
    """The inflated raster and the boxes near the UAV, made from ``lower_m``."""

    lower_m: FloatArray  # the raster they were made from
    inflated_m: FloatArray
    closed_m: FloatArray | None  # its grey closing, kept for the whole map (box_closing), or None
    window: tuple[int, int, int, int] | None = None  # (i0, i1, j0, j1) the boxes were cut from
    boxes: FloatArray | None = None


class FieldCache:
    """This mission's field reuse, obstacle and box cache, step belief and presumed cells.

    ``planning``, ``uav``, ``goal_m``, ``grid``: the mission's (the field is solved on ``grid``
    towards ``goal_m``). The keywords are the :class:`ecaaf.planning.planner.OnlinePlanner`
    attributes of the same names; ``window_m``, ``coarse_factor``, ``coarse_refresh_every``
    are ``planning.field``'s (the default, an infinite window, is the whole-area field) and
    ``reach_m`` how far the MPC's stages reach from the UAV (a field whose window no longer
    holds that square round the UAV is stale).
    """

    def __init__(
        self,
        planning: PlanningConfig,
        uav: UavConfig,
        goal_m: FloatArray,
        grid: FieldGrid,
        *,
        speed_floor_mps: float,
        field_refresh_every: int,
        route_check_m: float,
        box_window_m: float,
        box_closing: bool,
        field_vertical_extra_m: float,
        cautious_radius_m: float,
        presume_after_s: float,
        presume_radius_m: float,
        field_nlos_weight: float | None,
        window_m: float = math.inf,
        coarse_factor: int = 4,
        coarse_refresh_every: int = 1,
        reach_m: float = 0.0,
    ) -> None:
        self.planning, self.uav, self.goal_m, self.grid = planning, uav, goal_m, grid
        self.speed_floor_mps = speed_floor_mps
        self.field_refresh_every = field_refresh_every
        self.route_check_m = route_check_m
        self.box_window_m = box_window_m
        self.box_closing = box_closing
        self.field_vertical_extra_m = field_vertical_extra_m
        self.cautious_radius_m = cautious_radius_m
        self.presume_after_s = presume_after_s
        self.presume_radius_m = presume_radius_m
        self.field_nlos_weight = field_nlos_weight
        self.window_m, self.reach_m = window_m, reach_m
        self.coarse_refresh_every = coarse_refresh_every
        self.coarse_grid = coarse_grid(grid, coarse_factor)
        #: The coarse field of the area pricing the window's edge (None: none solved yet) and how
        #: many were solved.
        self.coarse_field: TimeToGoField | None = None
        self.coarse_recomputes = 0
        self.coarse_cache: dict[str, object] = {}
        self.optimistic_coarse_cache: dict[str, object] = {}
        self._coarse_age = 0  # replanning steps since the coarse field was solved
        # Raster box (i0, i1, j0, j1) that changed since the coarse field was solved (None: none).
        self._dirty: tuple[int, int, int, int] | None = None
        self._window: FieldWindow | None = None  # the last field's window
        #: The last field solved (or reused) and how many were solved.
        self.field: TimeToGoField | None = None
        self.field_recomputes = 0
        #: :func:`compute_time_to_go`'s caches: the step belief's field and the proven-bounds one.
        self.time_to_go_cache: dict[str, object] = {}
        self.optimistic_cache: dict[str, object] = {}
        self._age = 0  # steps the field has been reused
        self._obstacles: _Obstacles | None = None
        self._cautious_seen: NDArray[np.bool_] | None = None  # cells ever within cautious_radius_m
        #: goal_street_cells' last (cell size, raster shape, goal xy) and its cells.
        self._goal_street: tuple[tuple[float, ...], tuple[NDArray[np.intp], NDArray[np.intp]]] | None = None
        self._presumed: NDArray[np.bool_] | None = None  # unobservable cells taken as matter
        self._held_since_s: float | None = None  # hovering, held back by unknown space, since

    @property
    def nlos_weight(self) -> float:
        """The NLoS weight of the field's slowness: the MPC's own unless overridden (0 = time only)."""
        return self.planning.nlos_weight if self.field_nlos_weight is None else self.field_nlos_weight

    @property
    def presumed(self) -> NDArray[np.bool_] | None:
        """Cells presumed unobservable matter so far (None before the first presumption)."""
        return self._presumed

    # -- obstacles -----------------------------------------------------------------------------
    def obstacles(self, belief: PlannerBelief, p0: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(inflated raster, building boxes within ``box_window_m`` of the UAV), cached.

        Boxes are only needed for the B nearest to the horizon's path; labelling the window
        instead of the whole map is ~4x cheaper. A component cut by the window's edge still
        covers its cells inside it, which is all the MPC needs there.
        """
        lower = np.asarray(belief.obstacle_heights_m, dtype=float)
        c = belief.cell_m
        margin = self.planning.safety_margin_m
        r = round(self.box_window_m / c)
        ix, iy = int(p0[0] // c), int(p0[1] // c)
        win = (
            max(ix - r, 0),
            min(ix + r + 1, lower.shape[0]),
            max(iy - r, 0),
            min(iy + r + 1, lower.shape[1]),
        )
        cache = self._obstacles
        r_cells = margin_cells(margin, c)
        if cache is None or cache.lower_m.shape != lower.shape:
            self._changed((0, lower.shape[0], 0, lower.shape[1]), 0)
            infl = inflated_heights_m(lower, c, margin)
            closed = closed_heights_m(lower, r_cells) if self._keeps_closing(lower) else None
            self._obstacles = cache = _Obstacles(lower.copy(), infl, closed)
        elif (box := changed_box(cache.lower_m, lower)) is not None:
            self._changed(box, r_cells)
            infl = reinflated_heights_m(cache.inflated_m, cache.lower_m, lower, c, margin, box)
            closed = None
            if self._keeps_closing(lower):
                closed = (
                    closed_heights_m(lower, r_cells)
                    if cache.closed_m is None
                    else refreshed_locally(
                        cache.closed_m,
                        cache.lower_m,
                        lower,
                        2 * r_cells,
                        lambda a: closed_heights_m(a, r_cells),
                        box,
                    )
                )
            self._obstacles = cache = _Obstacles(lower.copy(), infl, closed)
        if cache.window != win:
            relevant = self.uav.min_altitude_m - margin
            # Walls the UAV cannot overfly once inflated form one height band (see building_boxes).
            wall = self.uav.max_altitude_m - margin
            if not self.box_closing:
                part = lower[win[0] : win[1], win[2] : win[3]]
            elif cache.closed_m is not None:
                part = cache.closed_m[win[0] : win[1], win[2] : win[3]]
            else:
                part = closed_window(lower, win, r_cells)
            boxes = building_boxes(part, c, relevant, wall_height_m=wall)
            boxes[:, [0, 2]] += win[0] * c
            boxes[:, [1, 3]] += win[2] * c
            cache.window, cache.boxes = win, boxes
        assert cache.boxes is not None
        return cache.inflated_m, cache.boxes

    def _changed(self, box: tuple[int, int, int, int], grow: int) -> None:
        """Add a changed raster box, grown by ``grow`` cells (inflation), to the box the coarse
        field has not seen."""
        i0, i1, j0, j1 = box[0] - grow, box[1] + grow, box[2] - grow, box[3] + grow
        d = self._dirty
        self._dirty = (
            (i0, i1, j0, j1) if d is None else (min(d[0], i0), max(d[1], i1), min(d[2], j0), max(d[3], j1))
        )

    def _keeps_closing(self, lower: FloatArray) -> bool:
        """Whether a closed raster is kept: it is kept for the whole map and refreshed where the
        map changed (exact: a closing reads 2 r cells round it), only while every cell is
        finite, as :func:`closed_window` leaves a window with a non-finite cell unclosed."""
        return self.box_closing and bool(np.isfinite(lower).all())

    # -- the step belief -----------------------------------------------------------------------
    def step_belief(self, belief: PlannerBelief, p0: FloatArray) -> PlannerBelief:
        """The belief with its cautious raster (``cautious_heights_m(margin_m, window)``, when it
        has one) on every cell the UAV has ever been within ``cautious_radius_m`` of, and the
        optimistic lower bounds beyond.

        Near the UAV an observed cell counts up to its upper bound (a wall whose top was never
        seen is not overflown; see :func:`ecaaf.planning.strategies.cautious_heights_m`). Far
        away the same rule enclosed the destination in columns merely crossed above (the field
        then had no free cell around the goal), so there the paper's optimism holds. "Near"
        sticks: the cells the UAV has once been near keep the rule (values recomputed from the
        current map at every step), so a street closed by walls of unseen height does not
        reopen in the field once the UAV turns away (the UAV then shuttled between two such
        streets, each open in the field only from afar).

        The destination's street (:meth:`goal_street_cells`) keeps its proven bounds: a column
        there merely crossed above is no roof. Cells presumed unobservable
        (:meth:`presume_unobservable`) and still unobserved count as walls the UAV cannot
        overfly.
        """
        cautious = getattr(belief, "cautious_heights_m", None)
        presumed = self._presumed
        if presumed is not None:
            observed = getattr(belief, "observed_mask", None)
            presumed = presumed & ~np.asarray(observed, dtype=bool) if observed is not None else presumed
        if cautious is None and (presumed is None or not presumed.any()):
            return belief
        lower = np.array(belief.obstacle_heights_m, dtype=float)
        if cautious is not None:
            c, r = belief.cell_m, self.cautious_radius_m
            i0, i1 = max(int((p0[0] - r) // c), 0), min(int((p0[0] + r) // c) + 1, lower.shape[0])
            j0, j1 = max(int((p0[1] - r) // c), 0), min(int((p0[1] + r) // c) + 1, lower.shape[1])
            seen = self._cautious_seen
            if seen is None or seen.shape != lower.shape:
                seen = np.zeros(lower.shape, dtype=bool)
            seen[i0:i1, j0:j1] = True
            self._cautious_seen = seen
            rows, cols = np.flatnonzero(seen.any(axis=1)), np.flatnonzero(seen.any(axis=0))
            win = (slice(rows[0], rows[-1] + 1), slice(cols[0], cols[-1] + 1))
            near = np.asarray(cautious(self.planning.safety_margin_m, win), dtype=float)
            lower[win] = np.where(seen[win], near, lower[win])
            # The destination's street: a column there merely crossed above is no roof.
            gi, gj = self.goal_street_cells(belief.cell_m, lower.shape)
            proven = np.asarray(belief.obstacle_heights_m, dtype=float)[gi, gj]
            lower[gi, gj] = np.where(proven > 0, lower[gi, gj], proven)
        if presumed is not None:
            lower[presumed] = np.maximum(lower[presumed], self.uav.max_altitude_m)
        return StepBelief(belief, lower)

    def goal_street_cells(
        self, cell_m: float, shape: tuple[int, ...]
    ) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """The raster cells (indices) that a mission's destination guarantees to be street:
        those whose centre lies within ``safety_margin_m + sqrt(2) * cell_m`` of the centre of
        the destination's cell.

        Endpoints are drawn or checked with :func:`ecaaf.experiments.endpoints.valid_cells`
        (clearance = the safety margin), whose test is exactly that every building cell's centre
        is at least that far from the endpoint cell's centre: the operator's knowledge of the
        destination, not of the city. A street round the destination seen only from above (its
        lower part below the camera's sight line) is then no roof that keeps the UAV out of the
        arrival tolerance.
        """
        key = (cell_m, *shape[:2], float(self.goal_m[0]), float(self.goal_m[1]))
        if self._goal_street is None or self._goal_street[0] != key:
            ci = np.floor(np.asarray(self.goal_m[:2], dtype=float) / cell_m)
            r = self.planning.safety_margin_m / cell_m + math.sqrt(2.0)
            k = math.ceil(r)
            di, dj = np.meshgrid(np.arange(-k, k + 1), np.arange(-k, k + 1), indexing="ij")
            near = di**2 + dj**2 < r**2
            i, j = di[near] + int(ci[0]), dj[near] + int(ci[1])
            inside = (i >= 0) & (i < shape[0]) & (j >= 0) & (j < shape[1])
            self._goal_street = key, (i[inside].astype(np.intp), j[inside].astype(np.intp))
        return self._goal_street[1]

    def presume_unobservable(
        self,
        plan: Plan,
        belief: PlannerBelief,
        v0: FloatArray,
        t_s: float,
        unobserved_at_m: FloatArray | None,
    ) -> tuple[Plan, bool]:
        """Take unknown cells the UAV keeps waiting at as matter (in this planner's belief only);
        returns the plan (its reason extended when cells were presumed) and whether new cells
        were presumed (the route changed: the planner restarts its stall clock).

        The time-to-go field treats unknown cells as free (optimistic, paper Sec. IV-C), but the
        safety gate never lets the UAV enter one: it waits until the camera has observed it. A
        cell that stays unobserved while the UAV hovers next to it, held back by it
        (``unobserved_at_m``: where this step's plans met unknown space), for ``presume_after_s``
        (the camera sweeps meanwhile) lies behind matter the camera sees first: the field's
        route there can never be flown (a wall's face cell mapped as ground by noisy onboard
        SLAM, the unseen building behind it). The unobserved cells within ``presume_radius_m``
        of that point become walls for the field, the MPC and the gate until they are observed
        (then the belief's evidence counts again).
        """
        q = unobserved_at_m
        if plan.source == "mpc" or q is None or float(np.linalg.norm(v0)) > 0.5:
            self._held_since_s = None
            return plan, False
        if self._held_since_s is None:
            self._held_since_s = t_s
        observed = getattr(belief, "observed_mask", None)
        if observed is None or t_s - self._held_since_s < self.presume_after_s - 1e-9:
            return plan, False
        obs = np.asarray(observed, dtype=bool)
        c = belief.cell_m
        x = (np.arange(obs.shape[0]) + 0.5) * c
        y = (np.arange(obs.shape[1]) + 0.5) * c
        near = (x[:, None] - q[0]) ** 2 + (y[None, :] - q[1]) ** 2 <= self.presume_radius_m**2
        new = near & ~obs
        if self._presumed is None:
            self._presumed = np.zeros(obs.shape, dtype=bool)
        changed = bool((new & ~self._presumed).any())
        if changed:
            self._presumed |= new
        self._held_since_s = None
        plan = dataclasses.replace(
            plan, reason=f"{plan.reason}; unobservable cells near ({q[0]:.1f}, {q[1]:.1f}) taken as matter"
        )
        return plan, changed

    # -- the field -----------------------------------------------------------------------------
    def update(
        self, belief: PlannerBelief, infl_full: FloatArray, p0: FloatArray, escaping: bool, fell_back: bool
    ) -> tuple[TimeToGoField, float]:
        """This step's time-to-go field (recomputed when :meth:`_stale`) and its wall time (s).

        ``infl_full``: the raster inflated by the full safety margin; ``escaping``: the UAV is
        inside that margin; ``fell_back``: the previous step flew no MPC plan (or there was none).
        """
        t_field = time.perf_counter()
        self._coarse_age += 1
        if self._stale(belief, infl_full, p0, escaping, fell_back):
            # Only the periodic refresh re-reads the belief's speed field (radio map, CSI); a
            # recompute triggered by new obstacles or a fallback reuses the last one.
            periodic = self.field is None or self._age + 1 >= self.field_refresh_every
            reuse = None if periodic else self.field
            fld = self._solve(belief, self.time_to_go_cache, infl_full, reuse, p0)
            self.field, self._age = fld, 0
            self.field_recomputes += 1
        else:
            assert self.field is not None
            fld, self._age = self.field, self._age + 1
        field_wall = time.perf_counter() - t_field
        return fld, field_wall

    def _stale(
        self, belief: PlannerBelief, infl: FloatArray, p0: FloatArray, escaping: bool, fell_back: bool
    ) -> bool:
        """Whether the time-to-go field must be recomputed this step.

        Recomputing costs a speed query at all 50 k cells plus fast marching (most of a replan),
        and the belief changes little in one period; the field is reused, at most
        ``field_refresh_every - 1`` steps in a row, unless the UAV is escaping, the previous step
        fell back, or a newly blocked cell lies on the descent path ``-grad T`` from the UAV
        (up to ``route_check_m``: the whole route): then the stale field would lead into a new
        wall. The MPC's collision constraints and the safety gate always use the current belief.
        """
        fld = self.field
        if fld is None or escaping or self._age + 1 >= self.field_refresh_every:
            return True
        if fell_back:
            return True
        win = self._window
        if win is not None and not win.contains(self.grid, p0, self.reach_m):
            return True  # the MPC's stages would leave the window: move it
        computed = bool(self.time_to_go_cache.get("computed"))  # a field was ever solved with this cache
        # Shared with the recompute that may follow (same raster, same cache entry).
        if win is None or win.covers(self.grid):
            blocked = cached_blocked_layers(
                self.time_to_go_cache,
                belief,
                self.planning.safety_margin_m,
                self.grid,
                infl,
                self.field_vertical_extra_m,
            )
        else:
            blocked = window_blocked_layers(
                self.time_to_go_cache,
                belief,
                self.grid,
                win,
                infl,
                self.planning.safety_margin_m,
                self.field_vertical_extra_m,
            )
        new = blocked & ~fld.blocked
        if computed and not new.any():
            return False
        i, j, l = fld.cell_index(fld.descent_path(p0, self.route_check_m, self.grid.xy_step_m))
        return bool(near_any(new, i, j, l).any())

    def _solve(
        self,
        belief: PlannerBelief,
        cache: dict[str, object],
        inflated_m: FloatArray,
        reuse: TimeToGoField | None,
        p0: FloatArray,
    ) -> TimeToGoField:
        """:func:`compute_time_to_go` with this mission's grid, bounds and solver; ``reuse``: a
        field whose speed and NLoS fields are taken instead of querying the belief again.

        With a window smaller than the area: the field of the window round ``p0``, its edge
        priced by the coarse field (:meth:`_coarse`); ``reuse`` counts only when it was solved
        on the same window (its arrays are the window's cells)."""
        window = place_window(self.grid, p0, self.window_m, self._snap_cells())
        self._window = window
        if not window.covers(self.grid):
            coarse = self._coarse(belief, inflated_m, window, cache is self.time_to_go_cache)
            wgrid = window.grid(self.grid)
            if reuse is not None and not (
                np.array_equal(reuse.grid.x_m, wgrid.x_m) and np.array_equal(reuse.grid.y_m, wgrid.y_m)
            ):
                reuse = None
            return compute_windowed_time_to_go(
                belief,
                self.goal_m,
                self.grid,
                window,
                inflated_m,
                coarse,
                cache,
                speed_mps=None if reuse is None else reuse.speed_mps,
                nlos_prob=None if reuse is None else reuse.nlos_prob,
                **self._solve_keywords(),
            )
        return compute_time_to_go(
            belief,
            self.goal_m,
            self.grid,
            self.planning.safety_margin_m,
            self.uav.max_speed_mps,
            self.speed_floor_mps,
            cache,
            inflated_m,
            self.field_vertical_extra_m,
            None if reuse is None else reuse.speed_mps,
            self.nlos_weight,
            None if reuse is None else reuse.nlos_prob,
            self.planning.field_solver,
        )

    def _solve_keywords(self) -> dict[str, object]:
        """:func:`compute_time_to_go`'s bounds and solver for this mission, as keywords."""
        return {
            "margin_m": self.planning.safety_margin_m,
            "max_speed_mps": self.uav.max_speed_mps,
            "speed_floor_mps": self.speed_floor_mps,
            "vertical_extra_m": self.field_vertical_extra_m,
            "nlos_weight": self.nlos_weight,
            "solver": self.planning.field_solver,
        }

    def _snap_cells(self) -> int:
        """The window moves in whole coarse cells (so it stays put, and its edge on coarse cells)."""
        return round(self.coarse_grid.xy_step_m / self.grid.xy_step_m)

    def _coarse(
        self, belief: PlannerBelief, inflated_m: FloatArray, window: FieldWindow, main: bool
    ) -> TimeToGoField:
        """The coarse field of the area for the window's edge, re-solved when
        ``coarse_refresh_every`` steps have passed or the raster changed outside ``window``
        since it was solved (inside, the window's own field sees the change); ``main``: the step
        belief's (else the proven bounds' for :meth:`optimistic_field`, solved each time)."""
        if main and self.coarse_field is not None and self._coarse_age < self.coarse_refresh_every:
            rows, cols = window.raster_window(self.grid, belief.cell_m)
            d = self._dirty
            if d is None or (
                d[0] >= (rows.start or 0)
                and d[1] <= rows.stop
                and d[2] >= (cols.start or 0)
                and d[3] <= cols.stop
            ):
                return self.coarse_field
        fld = compute_coarse_time_to_go(
            belief,
            self.goal_m,
            self.grid,
            self.coarse_grid,
            inflated_m,
            self.coarse_cache if main else self.optimistic_coarse_cache,
            **self._solve_keywords(),
        )
        if main:
            self.coarse_field, self._coarse_age, self._dirty = fld, 0, None
        self.coarse_recomputes += 1
        return fld

    def optimistic_field(
        self, base: PlannerBelief, proven_m: FloatArray, p0: FloatArray
    ) -> tuple[TimeToGoField, float]:
        """The field on the belief's proven lower bounds alone (no cautious raster, no presumed
        cells), used when the step belief's field cannot reach the UAV; and its wall time (s).

        The cautious raster counts columns merely crossed above up to ``upper - margin``; within
        its radius such columns round a destination in a narrow street enclosed the goal ball
        ("destination unreachable" short of a free goal). Unknown and partly known space is
        optimistic for the field (paper Sec. IV-C): only proven matter may make the destination
        unreachable. The gate keeps checking the cautious raster, so the UAV still never enters
        what it cannot prove free; it approaches, observes, replans.
        """
        t0 = time.perf_counter()
        infl = inflated_heights_m(proven_m, base.cell_m, self.planning.safety_margin_m)
        fld = self._solve(base, self.optimistic_cache, infl, self.field, p0)
        self.field, self._age = fld, 0
        self.field_recomputes += 1
        return fld, time.perf_counter() - t0

    def prepare(self, belief: PlannerBelief, position_m: FloatArray) -> float:
        """Pre-flight: solve the field once on the belief at the start, into the field cache only;
        returns its wall time (s).

        The first replanning step otherwise pays one-time costs: the compiled kernels' first
        load, the goal geometry, the blocked layers of the whole area and, for beliefs that are
        fixed functions of position (Baseline, GlobeMap), their one evaluation at the 50 k cell
        centres (memoised): about twice a later full recompute. Done before take-off, as the MPC
        is built before its first solve. Nothing else changes: the first replan still recomputes
        the field (the cache hands back whatever is unchanged, compared exactly), so every plan
        is the same as without it.
        """
        t0 = time.perf_counter()
        p0 = np.asarray(position_m, dtype=float).reshape(3)
        step = self.step_belief(belief, p0)
        infl, _ = self.obstacles(step, p0)
        self._solve(step, self.time_to_go_cache, infl, None, p0)
        return time.perf_counter() - t0
