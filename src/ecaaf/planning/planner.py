"""The online planner: one replanning step = time-to-go field + warm-started MPC + safety gate.

Each call of :meth:`OnlinePlanner.replan` (every ``PlanningConfig.replan_period_s``):

1. recompute the time-to-go field on the current belief (:mod:`ecaaf.planning.timetogo`);
   if the UAV cannot reach the destination in the belief, return a clean ``unreachable`` plan
   (braking to hover) with the reason, so the mission ends instead of hovering silently;
2. warm start = previous solution shifted by the elapsed stages and re-simulated from the
   measured state, its tail extended by following ``-grad T`` (first call: that rollout only);
3. per-stage data from the warm start: speed limit (floored by braking), collision margin
   (safety margin + distance flown between checked samples), NLoS fade; the 8 nearest boxes;
4. solve the MPC (:mod:`ecaaf.planning.mpc`): the linear face model, retried once with the
   smooth-max model when it fails;
5. safety gate: the accelerations are re-simulated exactly from the measured state and the
   path is checked cell by cell against the inflated obstacle raster (samples <= cell/2 apart),
   plus the speed, acceleration, altitude and area bounds. A plan that fails, a solver failure
   or a solve over ``solver_time_budget_s`` triggers the fallback: the shifted previous plan
   (ending in a brake) if it still passes the same gate, else braking to hover at maximum
   deceleration. Every fallback is counted in :attr:`OnlinePlanner.fallbacks`.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections import Counter
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from ecaaf.config import PlanningConfig, UavConfig
from ecaaf.errors import InputError
from ecaaf.planning.belief import (
    FloatArray,
    PlannerBelief,
    check_point_free,
    collision_mask,
    escape_margin,
    inflated_heights_m,
    margin_cells,
    sample_parabolas,
)
from ecaaf.planning.mpc import MpcProblem, MpcSettings, MpcSolution, SolveStats, StageData
from ecaaf.planning.obstacles import building_boxes, face_distance_m, nearest_boxes
from ecaaf.planning.timetogo import FieldGrid, TimeToGoField, blocked_layers, compute_time_to_go
from ecaaf.planning.trajectory import BOUND_TOL, Plan, braking_accels, simulate, trajectory_violation

__all__ = ["OnlinePlanner", "Plan", "braking_accels", "simulate"]


@dataclass(eq=False)
class _StepBelief:
    """A belief with this step's obstacle raster; everything else from the strategy."""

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


@dataclass
class OnlinePlanner:
    """LoS-aware online planner for one mission (one destination, one grid, one MPC build)."""

    planning: PlanningConfig
    uav: UavConfig
    area_m: tuple[float, float]
    goal_m: FloatArray
    xy_step_m: float = 4.0
    z_step_m: float = 10.0
    speed_floor_mps: float = 0.5
    settings: MpcSettings = field(default_factory=MpcSettings)
    stall_window_s: float = 60.0
    current_limit_horizon_s: float = 2.0
    field_refresh_every: int = 6
    route_check_m: float = 600.0
    box_window_m: float = 120.0
    field_vertical_extra_m: float = 2.5
    cautious_radius_m: float = 40.0
    fallbacks: Counter[str] = field(
        default_factory=Counter
    )  # shifted | brake | unsafe | unreachable | retry_lse
    history: list[SolveStats] = field(default_factory=list)

    def __post_init__(self) -> None:
        p = self.planning
        if not (p.horizon_s > 0 and p.dt_s > 0):
            raise InputError(f"planning.horizon_s ({p.horizon_s}) and dt_s ({p.dt_s}) must be positive")
        g = np.asarray(self.goal_m, dtype=float).reshape(-1)
        if g.size != 3:
            raise InputError("destination must be (x, y, z) in metres")
        self.goal_m = g
        self._check_in_volume("destination", g)
        self.grid = FieldGrid.for_area(
            *self.area_m, self.uav.min_altitude_m, self.uav.max_altitude_m, self.xy_step_m, self.z_step_m
        )
        self.N, self.dt = p.stages, p.dt_s

        def build(settings: MpcSettings) -> MpcProblem:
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

        self.problem = build(self.settings)
        # The face model fixes each constraint's face from the warm start; when that choice is
        # infeasible the smooth-max (LSE) model, which lets the solver switch faces, retries.
        self.retry_problem = (
            build(dataclasses.replace(self.settings, collision_model="lse"))
            if self.settings.collision_model == "face"
            else None
        )
        self._prev: Plan | None = None
        self._box_cache: (
            tuple[FloatArray, FloatArray, tuple[int, int, int, int] | None, FloatArray | None] | None
        ) = None
        self._best_ttg: tuple[float, float] | None = None  # (best T seen, time it was seen)
        self.field: TimeToGoField | None = None
        self._field_age = 0
        self.field_recomputes = 0
        self._field_cache: dict[str, object] = {}

    # -- validation ----------------------------------------------------------------------------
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

    def _obstacles(self, belief: PlannerBelief, p0: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(inflated raster, building boxes within ``box_window_m`` of the UAV), cached.

        Boxes are only needed for the B nearest to the horizon's path; labelling the window
        instead of the whole map is ~4x cheaper. A component cut by the window's edge still
        covers its cells inside it, which is all the MPC needs there.
        """
        lower = np.asarray(belief.obstacle_heights_m, dtype=float)
        c = belief.cell_m
        r = round(self.box_window_m / c)
        ix, iy = int(p0[0] // c), int(p0[1] // c)
        win = (
            max(ix - r, 0),
            min(ix + r + 1, lower.shape[0]),
            max(iy - r, 0),
            min(iy + r + 1, lower.shape[1]),
        )
        cache = self._box_cache
        if cache is None or not np.array_equal(cache[0], lower):
            infl = inflated_heights_m(lower, c, self.planning.safety_margin_m)
            self._box_cache = cache = (lower.copy(), infl, None, None)
        if cache[2] != win:
            relevant = self.uav.min_altitude_m - self.planning.safety_margin_m
            boxes = building_boxes(lower[win[0] : win[1], win[2] : win[3]], c, relevant)
            boxes[:, [0, 2]] += win[0] * c
            boxes[:, [1, 3]] += win[2] * c
            self._box_cache = cache = (cache[0], cache[1], win, boxes)
        assert cache[3] is not None
        return cache[1], cache[3]

    # -- the step ------------------------------------------------------------------------------
    def replan(
        self,
        belief: PlannerBelief,
        position_m: FloatArray,
        velocity_mps: FloatArray,
        t_s: float,
        current_speed_limit_mps: float | None = None,
    ) -> Plan:
        """One replanning step from the measured state; see the module docstring.

        ``current_speed_limit_mps``: the speed limit in force now (the UAV knows its own map-update
        rate); it caps the stages of the first ``current_limit_horizon_s`` so that the plan is
        flown as planned instead of time-scaled (optional; None = predicted limits only).
        """
        p0 = np.asarray(position_m, dtype=float).reshape(3)
        v0 = np.asarray(velocity_mps, dtype=float).reshape(3)
        if not np.all(np.isfinite(v0)):
            raise InputError("velocity contains NaN or infinity")
        self._check_in_volume("position", p0)
        belief = self._step_belief(belief, p0)
        infl, boxes = self._obstacles(belief, p0)
        first = self._prev is None
        if first:
            check_point_free("start", p0, infl, belief.cell_m)
            check_point_free("destination", self.goal_m, infl, belief.cell_m)
        margin, note, infl_full = self.planning.safety_margin_m, "", infl
        if collision_mask(p0[None], infl, belief.cell_m)[0]:
            # A building mapped after the UAV came this close: plan this step with the largest
            # margin the UAV still clears (whole cells), so it can fly out instead of freezing.
            margin, infl = escape_margin(
                belief.obstacle_heights_m, belief.cell_m, self.planning.safety_margin_m, p0
            )
            note = f"inside the safety margin of a newly mapped building: margin {margin:.0f} m this step"
        t_field = time.perf_counter()
        if self._field_stale(belief, infl_full, p0, bool(note)):
            # Only the periodic refresh re-reads the belief's speed field (radio map, CSI); a
            # recompute triggered by new obstacles or a fallback reuses the last one.
            periodic = self.field is None or self._field_age + 1 >= self.field_refresh_every
            fld = compute_time_to_go(
                belief,
                self.goal_m,
                self.grid,
                self.planning.safety_margin_m,
                self.uav.max_speed_mps,
                self.speed_floor_mps,
                self._field_cache,
                infl_full,
                self.field_vertical_extra_m,
                None if periodic or self.field is None else self.field.speed_mps,
            )
            self.field, self._field_age = fld, 0
            self.field_recomputes += 1
        else:
            assert self.field is not None
            fld, self._field_age = self.field, self._field_age + 1
        field_wall = time.perf_counter() - t_field
        ttg = float(fld.query(p0)[0])
        reason = ""
        # Escaping UAVs sit in blocked field cells: look for reached cells beyond the margin.
        # The coarse blocking (any fine cell of a 4 m cell) also closes narrow streets next to the
        # UAV in the field while the exact raster leaves them open: search 3 cells before
        # declaring the destination unreachable (1 cell ended seed 0 / baseline at 10 m).
        search = 3 + (int(np.ceil(self.planning.safety_margin_m / self.grid.xy_step_m)) if note else 0)
        # Only a destination inside a mapped building itself ends the mission: endpoints are
        # drawn with a clearance equal to the safety margin, so a wall mapped one cell off put the
        # goal inside the *inflated* raster (seed 1, ECAAF); the goal ball stays open in the field.
        raw = np.asarray(belief.obstacle_heights_m, dtype=float)
        if collision_mask(self.goal_m[None], raw, belief.cell_m)[0]:
            reason = "destination lies inside a mapped building"
        elif not fld.is_reachable(p0, search):
            reason = (
                "destination unreachable in the current belief: known buildings enclose the UAV or the goal"
            )
        elif self._stalled(ttg, t_s):
            reason = f"no progress towards the destination for {self.stall_window_s:.0f} s"
        if reason:
            return self._finish(self._brake(p0, v0, t_s, infl, belief, reason, ttg, field_wall, None, True))

        warm_p, warm_v, warm_a = self._warm_start(belief, fld, p0, v0, t_s, current_speed_limit_mps)
        data = self._stage_data(belief, fld, p0, v0, warm_p, warm_v, boxes, margin, current_speed_limit_mps)
        # The shifted plan was made under the previous limits: scale its velocities into this
        # step's (a warm start 3-7 m/s over the limit cost fatrop its whole iteration budget).
        sp = np.linalg.norm(warm_v[1:], axis=1)
        cap = 0.95 * data.speed_limit_mps
        warm_v = warm_v.copy()
        warm_v[1:] *= np.minimum(1.0, cap / np.maximum(sp, 1e-9))[:, None]
        sol = self.problem.solve(data, warm_p, warm_v, warm_a)
        plan, why = self._gate(sol, data, p0, v0, t_s, infl, belief, note, ttg, field_wall)
        if plan is None and self.retry_problem is not None:
            first_try = sol.stats
            sol = self.retry_problem.solve(data, warm_p, warm_v, warm_a)
            self.fallbacks["retry_lse"] += 1
            sol = dataclasses.replace(
                sol,
                stats=dataclasses.replace(
                    sol.stats,
                    status=f"face: {first_try.status}; lse: {sol.stats.status}",
                    iterations=first_try.iterations + sol.stats.iterations,
                    wall_s=first_try.wall_s + sol.stats.wall_s,
                ),
            )
            plan, why = self._gate(sol, data, p0, v0, t_s, infl, belief, note, ttg, field_wall)
        self.history.append(sol.stats)
        if plan is not None:
            if not sol.stats.success:
                self.fallbacks["unconverged_accepted"] += 1
            return self._finish(plan)
        return self._finish(self._fallback(p0, v0, t_s, infl, belief, why, ttg, field_wall, sol.stats))

    def _gate(
        self,
        sol: MpcSolution,
        data: StageData,
        p0: FloatArray,
        v0: FloatArray,
        t_s: float,
        infl: FloatArray,
        belief: PlannerBelief,
        note: str,
        ttg: float,
        field_wall: float,
    ) -> tuple[Plan | None, str]:
        """The solution as a plan if its exact re-simulation passes the safety gate.

        An unconverged iterate (fatrop at ``max_iter``: near corners and with a warm start far
        from the new optimum) is flown too when it is finite and passes the same exact checks
        as a converged one: safety is the gate's verdict, never the solver's status (issue 5);
        an unconverged plan is only less optimal, and the next replan improves on it.
        """
        if not np.all(np.isfinite(sol.accel_mps2)):
            return None, f"solver failed ({sol.stats.status})"
        if self.planning.enforce_time_budget and sol.stats.wall_s > self.planning.solver_time_budget_s:
            return None, f"solve took {sol.stats.wall_s * 1e3:.0f} ms > budget"
        pos, vel = simulate(p0, v0, sol.accel_mps2, self.dt)
        enforced = data.speed_limit_mps
        why = self.violation(pos, vel, sol.accel_mps2, infl, belief.cell_m, enforced)
        why = why or self._unobserved_prefix(belief, pos, vel, sol.accel_mps2)
        if why:
            return None, (why if sol.stats.success else f"solver failed ({sol.stats.status}); {why}")
        if not sol.stats.success:
            note = "; ".join(
                x for x in (note, f"unconverged ({sol.stats.status}), passed the safety gate") if x
            )
        plan = Plan(
            t_s,
            self.dt,
            pos,
            vel,
            sol.accel_mps2,
            "mpc",
            True,
            note,
            ttg,
            field_wall,
            sol.stats,
            speed_limit_mps=enforced,
        )
        return plan, ""

    def _unobserved_prefix(
        self, belief: PlannerBelief, pos: FloatArray, vel: FloatArray, acc: FloatArray
    ) -> str:
        """Why the part of a plan flown before the next replan, plus braking, is not in observed
        space ("" when it is, or when the belief has no ``observed_mask``).

        Unknown cells are free for the field and the far horizon (optimistic, paper Sec. IV-C),
        but the UAV must not *enter* one: the camera maps what lies ahead before the UAV gets
        there, so an unknown cell next to observed ground is usually the unseen wall that
        occludes it (seed 0, ECAAF: flown into a 73 m wall mapped only as ground in front).
        Skipped while the UAV itself is next to unknown cells (it must be able to move off).
        """
        mask = getattr(belief, "observed_mask", None)
        if mask is None:
            return ""
        obs = ndimage.binary_erosion(np.asarray(mask, dtype=bool), iterations=1, border_value=1)
        c = belief.cell_m
        speed = float(np.linalg.norm(vel[0]))
        horizon = self.planning.replan_period_s + speed / self.uav.max_accel_mps2 + self.dt
        n = min(self.N, max(1, math.ceil(horizon / self.dt)))
        path = sample_parabolas(pos[: n + 1], vel[: n + 1], acc[:n], self.dt, 0.5 * c)
        ix = np.clip((path[:, 0] // c).astype(np.intp), 0, obs.shape[0] - 1)
        iy = np.clip((path[:, 1] // c).astype(np.intp), 0, obs.shape[1] - 1)
        ok = obs[ix, iy]
        if not ok[0] or ok.all():
            return ""
        q = path[int(np.argmin(ok))]
        return f"path enters unobserved space at ({q[0]:.1f}, {q[1]:.1f}) before the next replan"

    def violation(
        self,
        pos: FloatArray,
        vel: FloatArray,
        acc: FloatArray,
        infl: FloatArray,
        cell_m: float,
        speed_limit_mps: FloatArray | None = None,
    ) -> str:
        """Why a trajectory is unsafe against the belief ("" when it passes every check)."""
        return trajectory_violation(pos, vel, acc, self.dt, self.uav, infl, cell_m, speed_limit_mps)

    # -- pieces --------------------------------------------------------------------------------
    def _step_belief(self, belief: PlannerBelief, p0: FloatArray) -> PlannerBelief:
        """The belief with its cautious raster (``cautious_heights_m``, when it has one) within
        ``cautious_radius_m`` of the UAV and the optimistic lower bounds beyond.

        Near the UAV an observed cell counts up to its upper bound (a wall whose top was never
        seen is not overflown; see :func:`ecaaf.planning.strategies.cautious_heights_m`). Far
        away the same rule enclosed the destination in columns merely crossed above (the field
        then had no free cell around the goal), so there the paper's optimism holds.
        """
        cautious = getattr(belief, "cautious_heights_m", None)
        if cautious is None:
            return belief
        lower = np.array(belief.obstacle_heights_m, dtype=float)
        c, r = belief.cell_m, self.cautious_radius_m
        i0, i1 = max(int((p0[0] - r) // c), 0), min(int((p0[0] + r) // c) + 1, lower.shape[0])
        j0, j1 = max(int((p0[1] - r) // c), 0), min(int((p0[1] + r) // c) + 1, lower.shape[1])
        lower[i0:i1, j0:j1] = np.asarray(cautious(self.planning.safety_margin_m), dtype=float)[i0:i1, j0:j1]
        return _StepBelief(belief, lower)

    def _field_stale(self, belief: PlannerBelief, infl: FloatArray, p0: FloatArray, escaping: bool) -> bool:
        """Whether the time-to-go field must be recomputed this step.

        Recomputing costs a speed query at all 50 k cells plus fast marching (most of a replan),
        and the belief changes little in one period; the field is reused, at most
        ``field_refresh_every - 1`` steps in a row, unless the UAV is escaping, the previous step
        fell back, or a newly blocked cell lies on the descent path ``-grad T`` from the UAV
        (up to ``route_check_m``: the whole route): then the stale field would lead into a new wall. The MPC's
        collision constraints and the safety gate always use the current belief.
        """
        fld, prev = self.field, self._prev
        if fld is None or escaping or self._field_age + 1 >= self.field_refresh_every:
            return True
        if prev is None or prev.source != "mpc":
            return True
        key = self._field_cache.get("blocked_key")
        blocked = blocked_layers(
            belief.obstacle_heights_m,
            belief.cell_m,
            self.planning.safety_margin_m,
            self.grid,
            infl,
            self.field_vertical_extra_m,
        )
        new = blocked & ~fld.blocked
        if key is not None and not new.any():
            return False
        new = ndimage.binary_dilation(new, iterations=1)
        i, j, l = fld.cell_index(fld.descent_path(p0, self.route_check_m, self.grid.xy_step_m))
        return bool(new[i, j, l].any())

    def _stalled(self, ttg: float, t_s: float) -> bool:
        if self._best_ttg is None or ttg < self._best_ttg[0] - 1.0:
            self._best_ttg = (ttg, t_s)
            return False
        return t_s - self._best_ttg[1] > self.stall_window_s

    def _finish(self, plan: Plan) -> Plan:
        if plan.unreachable:
            self.fallbacks["unreachable"] += 1
        elif plan.source != "mpc":
            self.fallbacks[plan.source] += 1
        if not plan.safe:
            self.fallbacks["unsafe"] += 1
        self._prev = plan
        return plan

    def _rollout(
        self,
        belief: PlannerBelief,
        fld: TimeToGoField,
        p0: FloatArray,
        v0: FloatArray,
        n: int,
        k0: int = 0,
        current_limit: float | None = None,
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Follow ``-grad T`` at 90 % of the predicted speed limit and of ``a_max``, n stages.

        The 10 % keeps the warm start strictly inside the speed and acceleration constraints:
        a start on their boundary cost both solvers 40+ iterations from rest.
        """
        u, dt = self.uav, self.dt
        p, v = np.empty((n + 1, 3)), np.empty((n + 1, 3))
        acc = np.zeros((n, 3))
        p[0], v[0] = p0, v0
        for k in range(n):
            _, grad = fld.query(p[k])
            gn = float(np.linalg.norm(grad))
            # The field's speed array (nearest cell): a belief query per point cost ~1 ms each.
            vlim = min(
                u.max_speed_mps,
                float(fld.speed_at(p[k]))
                if fld.speed_mps is not None
                else float(belief.predicted_speed_limit_mps(p[k][None])[0]),
            )
            if current_limit is not None and (k0 + k + 1) * dt <= self.current_limit_horizon_s + 1e-9:
                vlim = min(vlim, max(current_limit, self.speed_floor_mps))  # as in _stage_data
            to_goal = self.goal_m - p[k]
            vlim = min(vlim, float(np.linalg.norm(to_goal)) / (2 * dt))  # arrive instead of overshooting
            v_des = -grad / gn * 0.9 * vlim if gn > 1e-9 else np.zeros(3)
            a = (v_des - v[k]) / dt
            an = float(np.linalg.norm(a))
            if an > 0.9 * u.max_accel_mps2:
                a *= 0.9 * u.max_accel_mps2 / an
            acc[k] = a
            p[k + 1] = p[k] + v[k] * dt + 0.5 * a * dt * dt
            v[k + 1] = v[k] + a * dt
            p[k + 1, 2] = np.clip(p[k + 1, 2], u.min_altitude_m, u.max_altitude_m)
        return p, v, acc

    def _shifted_accels(self, t_s: float, p0: FloatArray) -> FloatArray | None:
        """The previous plan's accelerations from the stage the UAV has reached.

        The mission flies plans time-scaled (slower than planned where the actual speed limit is
        lower), so the elapsed time overestimates the progress: the shift is the plan stage
        nearest to the measured position among those up to the elapsed time.
        """
        prev = self._prev
        if prev is None or prev.unreachable:
            return None
        elapsed = round((t_s - prev.t0_s) / self.dt)
        n = prev.accel_mps2.shape[0]
        if elapsed < 0:
            return None
        last = min(elapsed, n - 1)
        d = np.linalg.norm(prev.position_m[: last + 1] - p0, axis=1)
        shift = int(np.argmin(d))
        return np.asarray(prev.accel_mps2[shift:], dtype=float)

    def _warm_start(
        self,
        belief: PlannerBelief,
        fld: TimeToGoField,
        p0: FloatArray,
        v0: FloatArray,
        t_s: float,
        current_limit: float | None = None,
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        head = self._shifted_accels(t_s, p0)
        if head is None or head.shape[0] == 0:
            # Cold start: brake to hover. A -grad T rollout as the first guess left fatrop without
            # convergence (100+ iterations) on the injected-failure scene; from hover it takes ~30.
            head = braking_accels(v0, self.N, self.dt, self.uav.max_accel_mps2)
        hp, hv = simulate(p0, v0, head, self.dt)
        tp, tv, ta = self._rollout(
            belief, fld, hp[-1], hv[-1], self.N - head.shape[0], head.shape[0], current_limit
        )
        return np.vstack([hp, tp[1:]]), np.vstack([hv, tv[1:]]), np.vstack([head, ta])

    def _stage_data(
        self,
        belief: PlannerBelief,
        fld: TimeToGoField,
        p0: FloatArray,
        v0: FloatArray,
        warm_p: FloatArray,
        warm_v: FloatArray,
        boxes: FloatArray,
        margin_m: float,
        current_limit: float | None = None,
    ) -> StageData:
        u, dt, N = self.uav, self.dt, self.N
        k = np.arange(1, N + 1)
        warm = warm_p[1:]
        # NLoS probes: each warm-start point and its 6 neighbours one field cell away.
        h = self.grid.xy_step_m
        offsets = np.vstack([np.zeros(3), h * np.eye(3), -h * np.eye(3)])  # (7, 3)
        probe = warm[None, :, :] + offsets[:, None, :]
        probe[..., :2] = np.clip(probe[..., :2], 0.0, np.array(self.area_m))
        probe[..., 2] = np.clip(probe[..., 2], u.min_altitude_m, u.max_altitude_m)
        span = np.maximum(np.stack([probe[1 + i, :, i] - probe[4 + i, :, i] for i in range(3)], axis=1), 1e-9)

        def central(f: FloatArray) -> FloatArray:
            return np.stack([(f[1 + i] - f[4 + i]) / span[:, i] for i in range(3)], axis=1)

        # Speed limit per stage: the belief's at the warm-start point (a linearised, clipped
        # model of it inside the NLP was tried and measured worse: median 58 vs 21 fatrop
        # iterations and 27 of 56 steps in fallback on the random-city test).
        sp = np.clip(
            np.nan_to_num(np.asarray(belief.predicted_speed_limit_mps(warm), dtype=float)), 0, u.max_speed_mps
        )
        if current_limit is not None and np.isfinite(current_limit):
            first = k * dt <= self.current_limit_horizon_s + 1e-9
            sp = np.where(first, np.minimum(sp, max(float(current_limit), self.speed_floor_mps)), sp)
        # Floor by what braking at 80 % of a_max allows, so the first stages stay strictly
        # feasible from the measured speed (at 100 % the NLP sits on its acceleration bound).
        floor = np.maximum(float(np.linalg.norm(v0)) - 0.8 * u.max_accel_mps2 * k * dt, 0.0) + 1e-3
        vlim = np.maximum(sp, floor)
        # Stage k's parabola is within (dt/4) * max(|v_k|, |v_k+1|) of a checked sample.
        v_start = np.concatenate([[float(np.linalg.norm(v0))], vlim[:-1]])
        base = margin_cells(margin_m, belief.cell_m) * belief.cell_m
        margin = base + np.maximum(v_start, vlim) * dt / 4 + 0.25
        clear = float(face_distance_m(boxes, p0[None]).min()) if boxes.shape[0] else np.inf
        if clear < margin[0] + 1.0:
            # Close to a box (escaping a newly mapped building, or a time-scaled path that ran
            # along the margin): the margins ramp up from the current clearance at the rate a
            # lateral acceleration of 0.4 a_max allows, so the first stages stay feasible.
            ramp = clear - 0.05 + 0.4 * u.max_accel_mps2 * ((k - 0.5) * dt) ** 2
            if margin_m < self.planning.safety_margin_m:
                ramp = np.maximum(ramp, base)
            margin = np.minimum(margin, ramp)
        # NLoS fade near the goal (see the mpc module): f = min(1, (1 + rho) T / (w N dt)).
        w = max(self.planning.nlos_weight, 1e-9)
        ttg_warm = fld.query(warm)[0]
        fade = np.clip((1 + self.settings.progress_weight) * ttg_warm / (w * N * dt), 0.0, 1.0)
        carrot, carrot_t, carrot_s = fld.carrots(
            warm,
            self.settings.carrot_lookahead_m,
            0.5 * self.grid.xy_step_m,
            (self.speed_floor_mps, u.max_speed_mps),
        )
        n = np.clip(np.nan_to_num(np.asarray(belief.predicted_nlos(probe), dtype=float)), 0.0, 1.0)
        x0 = np.concatenate([p0, v0])
        near = nearest_boxes(boxes, np.vstack([p0[None], warm_p]), self.problem.B)
        return StageData(
            x0, vlim, margin, fade, near, carrot, carrot_t, carrot_s, n[0], central(n), warm.copy()
        )

    def _fallback(
        self,
        p0: FloatArray,
        v0: FloatArray,
        t_s: float,
        infl: FloatArray,
        belief: PlannerBelief,
        why: str,
        ttg: float,
        field_wall: float,
        stats: SolveStats | None,
    ) -> Plan:
        head = self._shifted_accels(t_s, p0)
        if head is not None and head.shape[0] > 0:
            _, hv = simulate(p0, v0, head, self.dt)
            acc = np.vstack(
                [head, braking_accels(hv[-1], self.N - head.shape[0], self.dt, self.uav.max_accel_mps2)]
            )
            pos, vel = simulate(p0, v0, acc, self.dt)
            if not (
                self.violation(pos, vel, acc, infl, belief.cell_m)
                or self._unobserved_prefix(belief, pos, vel, acc)
            ):
                return Plan(t_s, self.dt, pos, vel, acc, "shifted", True, why, ttg, field_wall, stats)
        return self._brake(p0, v0, t_s, infl, belief, why, ttg, field_wall, stats, False)

    def _brake(
        self,
        p0: FloatArray,
        v0: FloatArray,
        t_s: float,
        infl: FloatArray,
        belief: PlannerBelief,
        why: str,
        ttg: float,
        field_wall: float,
        stats: SolveStats | None,
        unreachable: bool,
    ) -> Plan:
        acc = braking_accels(v0, self.N, self.dt, self.uav.max_accel_mps2)
        pos, vel = simulate(p0, v0, acc, self.dt)
        unsafe = self.violation(pos, vel, acc, infl, belief.cell_m)
        reason = why + (f"; braking path unsafe: {unsafe}" if unsafe else "")
        return Plan(
            t_s, self.dt, pos, vel, acc, "brake", not unsafe, reason, ttg, field_wall, stats, unreachable
        )
