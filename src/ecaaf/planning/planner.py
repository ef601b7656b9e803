"""The online planner: one replanning step = time-to-go field + warm-started MPC + safety gate.

Each call of :meth:`OnlinePlanner.replan` (every ``PlanningConfig.replan_period_s``):

1. the step's belief and obstacles (:class:`~ecaaf.planning.field_cache.FieldCache`): the
   cautious raster near the UAV, the inflated raster, the building boxes near the UAV; the
   time-to-go field on that belief, reused while it is not stale (:mod:`ecaaf.planning.field`);
   if the UAV cannot reach the destination in the belief, return a clean ``unreachable`` plan
   (braking to hover) with the reason; if it has made no progress and found no new ground for
   ``stall_window_s`` although the field reaches the destination, a ``stalled`` one (a planner
   defect, not a verdict on the destination), so the mission ends instead of hovering silently
   (:meth:`OnlinePlanner.state` then says where the planner stood);
2. warm start = the previous solution's path from the stage the UAV has reached (the MPC retimes
   it from the measured state), its tail extended by following ``-grad T`` (first call: brake);
3. per-stage data from the warm start: speed limit (floored by braking), collision margin
   (safety margin + distance flown between checked samples), NLoS fade; the 8 nearest boxes;
   the cone models of ``T`` with apexes along ``-grad T`` kept in sight of their stage
   (:mod:`ecaaf.planning.warmstart`);
4. solve the MPC (:mod:`ecaaf.planning.mpc`): the linear face model; a converged plan the
   gate rejects for a box is solved again with faces and boxes re-chosen from itself; then
   the face model with soft collision constraints; last the smooth-max (LSE) model;
5. safety gate (:class:`~ecaaf.planning.safety.SafetyGate`): the accelerations are
   re-simulated exactly from the measured state and the path is checked cell by cell against
   the inflated obstacle raster (samples <= cell/2 apart), plus the speed, acceleration,
   altitude and area bounds. A plan that fails, a solver failure or a solve over
   ``solver_time_budget_s`` triggers the fallback: the shifted previous plan (ending in a
   brake) if it still passes the same gate, else braking to hover at maximum deceleration.
   Every fallback is counted in :attr:`OnlinePlanner.fallbacks`;
6. unknown space the UAV keeps hovering at, held back by the gate, for ``presume_after_s`` is
   presumed matter from then on (until observed), so that the field routes round it instead
   of into a place the gate never lets the UAV enter.

The per-step values (measured state, step belief, rasters, field, time-to-go) travel as one
:class:`~ecaaf.planning.context.ReplanContext`.
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import ndimage

from ecaaf.config import PlanningConfig, UavConfig
from ecaaf.errors import InputError
from ecaaf.planning.belief import PlannerBelief
from ecaaf.planning.context import ReplanContext
from ecaaf.planning.field import FieldGrid, TimeToGoField
from ecaaf.planning.field_cache import FieldCache, StepBelief
from ecaaf.planning.mpc import MpcProblem, MpcSettings, MpcSolution, SolveStats, StageData
from ecaaf.planning.raster import (
    FloatArray,
    check_point_free,
    collision_mask,
    escape_margin,
    inflated_heights_m,
)
from ecaaf.planning.safety import SafetyGate, interleaved_nearest_boxes
from ecaaf.planning.trajectory import BOUND_TOL, INFLATED_WHY, Plan, braking_accels, simulate
from ecaaf.planning.warmstart import Horizon, stage_data, warm_start

__all__ = [
    "OnlinePlanner",
    "Plan",
    "PlannerState",
    "StallClock",
    "braking_accels",
    "connected_in_raster",
    "simulate",
]


@dataclass
class OnlinePlanner:
    """LoS-aware online planner for one mission (one destination, one grid, one MPC build).

    The planner's constants come from the scenario's ``planning.field``, ``planning.mpc`` and
    ``planning.safety`` sections (:mod:`ecaaf.config.planning`); ``settings`` overrides the MPC's
    (None: :meth:`MpcSettings.from_config` of ``planning.mpc``, the machine settings at their
    defaults).
    """

    planning: PlanningConfig
    uav: UavConfig
    area_m: tuple[float, float]
    goal_m: FloatArray
    settings: MpcSettings | None = None
    #: shifted | brake | unsafe | unreachable | stalled | retry_face | retry_soft | retry_lse |
    #: unconverged_accepted | solver_fault
    fallbacks: Counter[str] = dataclasses.field(default_factory=Counter)
    history: list[SolveStats] = dataclasses.field(default_factory=list)

    def __post_init__(self) -> None:
        p = self.planning
        fc, mc, sc = p.field, p.mpc, p.safety
        settings = self.settings if self.settings is not None else MpcSettings.from_config(mc)
        self.settings = settings
        if not (p.horizon_s > 0 and p.dt_s > 0):
            raise InputError(f"planning.horizon_s ({p.horizon_s}) and dt_s ({p.dt_s}) must be positive")
        g = np.asarray(self.goal_m, dtype=float).reshape(-1)
        if g.size != 3:
            raise InputError("destination must be (x, y, z) in metres")
        self.goal_m = g
        self._check_in_volume("destination", g)
        self.grid = FieldGrid.for_area(
            *self.area_m, self.uav.min_altitude_m, self.uav.max_altitude_m, fc.xy_step_m, fc.z_step_m
        )
        self.N, self.dt = p.stages, p.dt_s
        self.problem = self._mpc(settings)
        # The face model fixes each constraint's face from the warm start; when that choice is
        # infeasible the smooth-max (LSE) model, which lets the solver switch faces, retries.
        self.retry_problem = (
            self._mpc(dataclasses.replace(settings, collision_model="lse"))
            if settings.collision_model == "face" and mc.lse_retry
            else None
        )
        self.soft_problem = (
            self._mpc(dataclasses.replace(settings, soft_collision_weight=mc.soft_retry_weight))
            if mc.soft_retry_weight > 0 and settings.collision_model == "face"
            else None
        )
        self.fields = FieldCache(
            p,
            self.uav,
            self.goal_m,
            self.grid,
            speed_floor_mps=fc.speed_floor_mps,
            field_refresh_every=fc.field_refresh_every,
            route_check_m=fc.route_check_m,
            box_window_m=sc.box_window_m,
            box_closing=sc.box_closing,
            field_vertical_extra_m=fc.field_vertical_extra_m,
            cautious_radius_m=sc.cautious_radius_m,
            presume_after_s=sc.presume_after_s,
            presume_radius_m=sc.presume_radius_m,
            field_nlos_weight=fc.field_nlos_weight,
            window_m=fc.window_m,
            coarse_factor=fc.coarse_factor,
            coarse_refresh_every=fc.coarse_refresh_every,
            reach_m=self.uav.max_speed_mps * p.horizon_s,
        )
        self.horizon = Horizon(
            self.N,
            self.dt,
            self.uav,
            self.area_m,
            self.goal_m,
            fc.speed_floor_mps,
            mc.current_limit_horizon_s,
        )
        self.gate = SafetyGate(p, self.uav, self.dt, self.N)
        self.stall = StallClock(sc.stall_window_s, sc.stall_ground_cell_m)
        self._prev: Plan | None = None
        self._last: ReplanContext | None = None  # the last step's context (for :meth:`state`)

    def _mpc(self, settings: MpcSettings) -> MpcProblem:
        """The MPC of this mission's horizon, bounds and weights with ``settings``."""
        p = self.planning
        return MpcProblem(
            self.N,
            self.dt,
            self.area_m,
            (self.uav.min_altitude_m, self.uav.max_altitude_m),
            self.uav.max_speed_mps,
            self.uav.max_accel_mps2,
            p.nlos_weight,
            p.solver_time_budget_s,
            settings,
        )

    @property
    def field(self) -> TimeToGoField | None:
        """The last time-to-go field (None before the first replan)."""
        return self.fields.field

    @property
    def field_recomputes(self) -> int:
        """How many time-to-go fields were solved (pre-flight excluded)."""
        return self.fields.field_recomputes

    def prepare(self, belief: PlannerBelief, position_m: FloatArray) -> float:
        """Pre-flight field solve into the cache (:meth:`FieldCache.prepare`); its wall time (s)."""
        return self.fields.prepare(belief, position_m)

    def _check_in_volume(self, name: str, p: FloatArray) -> None:
        if not np.all(np.isfinite(p)):
            raise InputError(f"{name} contains NaN or infinity")
        sx, sy = self.area_m
        if not (0 <= p[0] <= sx and 0 <= p[1] <= sy):
            raise InputError(
                f"{name} = ({p[0]:.1f}, {p[1]:.1f}) lies outside the area [0, {sx}] x [0, {sy}] m"
            )
        lo, hi = self.uav.min_altitude_m, self.uav.max_altitude_m
        if not (lo - BOUND_TOL <= p[2] <= hi + BOUND_TOL):
            raise InputError(
                f"{name} altitude {p[2]:.1f} m is outside [min_altitude_m, max_altitude_m] = [{lo}, {hi}] m"
            )

    # -- the step ------------------------------------------------------------------------------
    def replan(
        self,
        belief: PlannerBelief,
        position_m: FloatArray,
        velocity_mps: FloatArray,
        t_s: float,
        current_speed_limit_mps: float | None = None,
        solver_fault: bool = False,
    ) -> Plan:
        """One replanning step from the measured state; see the module docstring.

        ``current_speed_limit_mps``: the speed limit in force now (the UAV knows its own map-update
        rate); it caps the stages of the first ``current_limit_horizon_s`` so that the plan is
        flown as planned instead of time-scaled (optional; None = predicted limits only).
        ``solver_fault``: this step's MPC solve fails (an injected fault, :mod:`ecaaf.sim.faults`):
        no solution, the fallback of step 5 (counted as ``solver_fault`` too).
        """
        p0 = np.asarray(position_m, dtype=float).reshape(3)
        v0 = np.asarray(velocity_mps, dtype=float).reshape(3)
        if not np.all(np.isfinite(v0)):
            raise InputError("velocity contains NaN or infinity")
        self._check_in_volume("position", p0)
        # 1. The step's belief, obstacles and field. Proven matter only (the belief's lower
        # bounds) is kept aside, before the cautious raster replaces it near the UAV: a column
        # merely crossed above is no building (see _end_reason).
        proven_m = np.asarray(belief.obstacle_heights_m, dtype=float)
        belief = self.fields.step_belief(belief, p0)
        infl, boxes = self.fields.obstacles(belief, p0)
        margin = self.planning.safety_margin_m
        if self._prev is None:
            check_point_free("start", p0, infl, belief.cell_m)
            proven_infl = inflated_heights_m(proven_m, belief.cell_m, margin)
            check_point_free("destination", self.goal_m, proven_infl, belief.cell_m)
        note, infl_full = "", infl
        if collision_mask(p0[None], infl, belief.cell_m)[0]:
            # A building mapped after the UAV came this close: plan this step with the largest
            # margin the UAV still clears (whole cells), so it can fly out instead of freezing.
            margin, infl = escape_margin(belief.obstacle_heights_m, belief.cell_m, margin, p0)
            note = f"inside the safety margin of a newly mapped building: margin {margin:.0f} m this step"
        fell_back = self._prev is None or self._prev.source != "mpc"
        fld, field_wall = self.fields.update(belief, infl_full, p0, bool(note), fell_back)
        # Escaping UAVs sit in blocked field cells: look for reached cells beyond the margin.
        search = 3 + (int(np.ceil(self.planning.safety_margin_m / self.grid.xy_step_m)) if note else 0)
        if isinstance(belief, StepBelief) and not fld.is_reachable(p0, search):
            fld, extra_s = self.fields.optimistic_field(belief.base, proven_m, p0)
            field_wall += extra_s
        ctx = ReplanContext(
            p0=p0,
            v0=v0,
            t_s=t_s,
            belief=belief,
            infl=infl,
            margin_m=margin,
            boxes=boxes,
            field=fld,
            ttg=float(fld.query(p0)[0]),
            field_wall=field_wall,
            note=note,
            prev=self._prev,
            current_limit_mps=current_speed_limit_mps,
        )
        self._last = ctx
        reason, stalled = self._end_reason(ctx, proven_m, search)
        if reason:
            return self._finish(self.gate.brake(ctx, reason, None, unreachable=not stalled, stalled=stalled))
        if solver_fault:
            stats = SolveStats(
                self.problem.settings.solver, "failed (injected fault)", False, 0, 0.0, math.nan
            )
            self.history.append(stats)
            self.fallbacks["solver_fault"] += 1
            fallback = self.gate.fallback(ctx, "MPC solver failed (injected fault)", stats)
            return self._finish(self._presume_unobservable(fallback, ctx))

        # 2.-3. Warm start and stage data.
        warm_p, warm_v, warm_a = warm_start(ctx, self.horizon)
        data = stage_data(
            ctx, warm_p, warm_v, self.horizon, self.planning, self.problem.settings, self.fields.nlos_weight
        )
        # The shifted plan was made under the previous limits: scale its velocities into this
        # step's (a warm start 3-7 m/s over the limit cost fatrop its whole iteration budget).
        sp = np.linalg.norm(warm_v[1:], axis=1)
        cap = 0.95 * data.speed_limit_mps
        warm_v = warm_v.copy()
        warm_v[1:] *= np.minimum(1.0, cap / np.maximum(sp, 1e-9))[:, None]
        warm = (warm_p, warm_v, warm_a)

        # 4.-5. Solve, gate, retry.
        sol = self.problem.solve(data, *warm)
        plan, why = self.gate.check(sol, data, ctx)
        att = _Attempt(sol, plan, why, f"face: {sol.stats.status}")
        if att.plan is None and att.sol.stats.success and INFLATED_WHY in att.why:
            # A converged face plan that cuts an inflated box crossed it where its fixed faces
            # did not look: the faces and the boxes re-chosen from that plan fence it off, in the
            # compiled face model (a fraction of the LSE retry's cost on the VM). The boxes are
            # taken in turn from the warm start's selection and from the rejected path's.
            path = np.vstack([p0[None], att.sol.position_m])
            data = dataclasses.replace(
                data, boxes=interleaved_nearest_boxes(boxes, data.boxes, path, self.problem.B)
            )
            guess = (att.sol.position_m, att.sol.velocity_mps, att.sol.accel_mps2)
            att = self._retry(att, self.problem, "retry_face", "face again", data, guess, ctx)
        if att.plan is None and self.soft_problem is not None:
            att = self._retry(att, self.soft_problem, "retry_soft", "soft", data, warm, ctx)
        if att.plan is None and self.retry_problem is not None:
            att = self._retry(att, self.retry_problem, "retry_lse", "lse", data, warm, ctx)
        self.history.append(att.sol.stats)
        if att.plan is not None and not att.sol.stats.success:
            self.fallbacks["unconverged_accepted"] += 1
        plan = att.plan if att.plan is not None else self.gate.fallback(ctx, att.why, att.sol.stats)
        # 6. Unknown space the UAV keeps being held back by becomes matter.
        return self._finish(self._presume_unobservable(plan, ctx))

    def _retry(
        self,
        last: _Attempt,
        problem: MpcProblem,
        key: str,
        label: str,
        data: StageData,
        guess: tuple[FloatArray, FloatArray, FloatArray],
        ctx: ReplanContext,
    ) -> _Attempt:
        """Solve again with ``problem`` from ``guess``, counted as fallback ``key``; its
        statistics count every solve so far (:func:`_after_retry`)."""
        sol = _after_retry(problem.solve(data, *guess), last.statuses, last.sol.stats, label)
        self.fallbacks[key] += 1
        plan, why = self.gate.check(sol, data, ctx)
        return _Attempt(sol, plan, why, sol.stats.status)

    def _end_reason(self, ctx: ReplanContext, proven_m: FloatArray, search: int) -> tuple[str, bool]:
        """Why the mission must end at this step ("" when it goes on), and whether it is a stall.

        Unreachable is a verdict of the belief: the destination lies in a mapped building, or
        the field and the exact raster find no path from the UAV. A stall (no progress and no
        new ground for the stall window, :class:`StallClock`) is no such verdict: the field
        still reaches the destination, so the planner failed to follow it.

        Only a destination inside a mapped building itself ends the mission: endpoints are
        drawn with a clearance equal to the safety margin, so a wall mapped one cell off may put
        the goal inside the *inflated* raster; the goal ball stays open in the field. The proven
        lower bounds decide, not the cautious raster: within its radius a goal column crossed
        above counts up to its upper bound, which closed free destinations. The coarse field
        blocks a cell if any of its fine cells is blocked, which also closes narrow streets
        next to the UAV that the exact raster leaves open: the field is searched ``search``
        cells round the UAV, then the exact raster's connectivity
        (:func:`connected_in_raster`), before the destination is declared unreachable.
        """
        cell = ctx.belief.cell_m
        if collision_mask(self.goal_m[None], proven_m, cell)[0]:
            return "destination lies inside a mapped building", False
        fld = ctx.field
        if not (
            fld.is_reachable(ctx.p0, search)
            or connected_in_raster(ctx.p0, ctx.infl, cell, fld, self.planning.field.fine_reach_radius_m)
        ):
            return (
                "destination unreachable in the current belief: known buildings enclose the UAV or the goal",
                False,
            )
        if self.stall.stalled(ctx.p0, ctx.ttg, ctx.t_s):
            return (
                f"stalled: no progress towards the destination and no new ground for "
                f"{self.stall.window_s:.0f} s, though the field reaches it",
                True,
            )
        return "", False

    def state(self) -> PlannerState | None:
        """Where the planner stood at its last replanning step (None before the first): the
        measured state, the field there, the stall clock, the plan and the last MPC solve."""
        ctx, plan = self._last, self._prev
        if ctx is None or plan is None:
            return None
        best = self.stall.best
        return PlannerState(
            t_s=float(ctx.t_s),
            position_m=_xyz(ctx.p0),
            velocity_mps=_xyz(ctx.v0),
            goal_distance_m=float(np.linalg.norm(self.goal_m - ctx.p0)),
            time_to_go_s=float(ctx.ttg),
            field_reaches_position=bool(ctx.field.is_reachable(ctx.p0, 3)),
            best_time_to_go_s=None if best is None else float(best[0]),
            best_time_to_go_at_s=None if best is None else float(best[1]),
            speed_limit_mps=None if ctx.current_limit_mps is None else float(ctx.current_limit_mps),
            plan_source=plan.source,
            plan_reason=plan.reason,
            solver_status=self.history[-1].status if self.history else "",
            fallbacks=dict(sorted(self.fallbacks.items())),
        )

    def _presume_unobservable(self, plan: Plan, ctx: ReplanContext) -> Plan:
        """:meth:`FieldCache.presume_unobservable`; new presumed cells restart the stall clock
        (the route changed)."""
        plan, changed = self.fields.presume_unobservable(
            plan, ctx.belief, ctx.v0, ctx.t_s, ctx.unobserved_at_m
        )
        if changed:
            self.stall.restart()
        return plan

    def _finish(self, plan: Plan) -> Plan:
        if plan.unreachable:
            self.fallbacks["unreachable"] += 1
        elif plan.stalled:
            self.fallbacks["stalled"] += 1
        elif plan.source != "mpc":
            self.fallbacks[plan.source] += 1
        if not plan.safe:
            self.fallbacks["unsafe"] += 1
        self._prev = plan
        return plan


@dataclass(frozen=True)
class PlannerState:
    """The planner at one replanning step (:meth:`OnlinePlanner.state`), kept in the record of
    a mission that ends without arriving, so that a stall can be read without a replay."""

    t_s: float  #: time of the step, s
    position_m: tuple[float, float, float]  #: measured position, m
    velocity_mps: tuple[float, float, float]  #: measured velocity, m/s
    goal_distance_m: float  #: straight distance to the destination, m
    time_to_go_s: float  #: the field's T at the position, s
    field_reaches_position: bool  #: a field cell connected to the goal lies next to the UAV
    best_time_to_go_s: float | None  #: the stall clock's best T since its last restart, s
    best_time_to_go_at_s: float | None  #: when it was set, s
    speed_limit_mps: float | None  #: the speed limit in force (None: not given), m/s
    plan_source: str  #: mpc | shifted | brake
    plan_reason: str  #: why the plan is a fallback or ends the mission ("" if neither)
    solver_status: str  #: the last MPC solve's status ("" before the first)
    fallbacks: dict[str, int]  #: :attr:`OnlinePlanner.fallbacks` so far

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready values."""
        return {
            **dataclasses.asdict(self),
            "position_m": list(self.position_m),
            "velocity_mps": list(self.velocity_mps),
        }

    def describe(self) -> str:
        """One line: where, how far, the field and the last solve."""
        x, y, z = self.position_m
        best = (
            ""
            if self.best_time_to_go_s is None
            else (f", best T {self.best_time_to_go_s:.1f} s at t = {self.best_time_to_go_at_s:.1f} s")
        )
        limit = "" if self.speed_limit_mps is None else f", speed limit {self.speed_limit_mps:.1f} m/s"
        return (
            f"t = {self.t_s:.1f} s at ({x:.1f}, {y:.1f}, {z:.1f}) m, {self.goal_distance_m:.1f} m from "
            f"the destination, field T {self.time_to_go_s:.1f} s"
            f"{'' if self.field_reaches_position else ' (field does not reach the UAV)'}{best}{limit}; "
            f"plan {self.plan_source}{': ' + self.plan_reason if self.plan_reason else ''}; "
            f"last solve {self.solver_status or 'none'}"
        )


def _xyz(v: FloatArray) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


@dataclass(frozen=True)
class _Attempt:
    """One solve of a replanning step, gated: the plan (None if rejected) and why not."""

    sol: MpcSolution
    plan: Plan | None
    why: str
    statuses: str  # every solve's status so far, in order


def _after_retry(sol: MpcSolution, earlier: str, first_try: SolveStats, label: str) -> MpcSolution:
    """The retry's solution with statistics that count every solve (status, time, iterations)."""
    stats = dataclasses.replace(
        sol.stats,
        status=f"{earlier}; {label}: {sol.stats.status}",
        iterations=first_try.iterations + sol.stats.iterations,
        wall_s=first_try.wall_s + sol.stats.wall_s,
    )
    return dataclasses.replace(sol, stats=stats)


class StallClock:
    """No progress and no new ground for ``window_s``.

    The clock restarts when T falls 1 s below its best since the last restart (progress),
    and when the UAV enters a ``ground_cell_m`` square it has never been over (exploration).
    With progress alone the best T, set on an optimistic route through unknown space, stayed
    out of reach once the map filled that space, and the window ran out while the UAV flew its
    real, longer route. Judging by the belief instead (T changing at a past position) failed the
    other way: the cautious raster near the UAV moves with it, so a UAV shuttling along one
    street "learned" at every replan. New ground is finite, so exploration cannot keep the clock
    going forever; hovering or shuttling over known ground stalls after one window.
    """

    def __init__(self, window_s: float, ground_cell_m: float) -> None:
        self.window_s, self.ground_cell_m = window_s, ground_cell_m
        self._best: tuple[float, float] | None = None  # (best T since the clock started, when)
        self._ground: set[tuple[int, int]] = set()  # squares the UAV has been over

    def stalled(self, p0: FloatArray, ttg: float, t_s: float) -> bool:
        """Record this step (position, time-to-go, time); whether the window has run out."""
        cell = self.ground_cell_m
        square = (int(np.floor(p0[0] / cell)), int(np.floor(p0[1] / cell)))
        new_ground = square not in self._ground
        self._ground.add(square)
        if self._best is None or new_ground or ttg < self._best[0] - 1.0:
            self._best = (ttg, t_s)
            return False
        return t_s - self._best[1] > self.window_s

    def restart(self) -> None:
        """Start the window again at the next step (the route changed)."""
        self._best = None

    @property
    def best(self) -> tuple[float, float] | None:
        """(best time-to-go since the clock last started, s; when, s), None right after a restart."""
        return self._best


def connected_in_raster(
    p0: FloatArray, infl: FloatArray, cell_m: float, fld: TimeToGoField, radius_m: float
) -> bool:
    """Whether the UAV's free cells at its altitude (exact raster ``infl``, 4-connected, within
    ``radius_m``) reach a field cell connected to the goal.

    The field blocks a 4 m cell if any of its 1 m cells is blocked, so a slot the exact raster
    leaves open (3 m between a wall's margin and the area's edge) is closed in it, on a route
    the gate lets the UAV fly. The coarse check stays the first one (it is cheap).
    """
    c, g = cell_m, fld.grid
    r = math.ceil(radius_m / c)
    i, j = int(p0[0] // c), int(p0[1] // c)
    i0, j0 = max(i - r, 0), max(j - r, 0)
    free = np.asarray(infl[i0 : i + r + 1, j0 : j + r + 1]) < p0[2]
    if not (0 <= i - i0 < free.shape[0] and 0 <= j - j0 < free.shape[1]) or not free[i - i0, j - j0]:
        return False
    labels, _ = ndimage.label(free)
    ii, jj = np.nonzero(labels == labels[i - i0, j - j0])
    ix = np.clip(np.rint(((ii + i0 + 0.5) * c - g.x_m[0]) / g.xy_step_m).astype(np.intp), 0, g.x_m.size - 1)
    iy = np.clip(np.rint(((jj + j0 + 0.5) * c - g.y_m[0]) / g.xy_step_m).astype(np.intp), 0, g.y_m.size - 1)
    layers = np.abs(g.z_m - p0[2]) <= g.z_step_m
    return bool(fld.reached[ix, iy][:, layers].any())
