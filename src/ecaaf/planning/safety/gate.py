"""The online planner's safety gate and fallbacks.

Every plan is re-simulated exactly from the measured state and checked against the step's
belief before it is flown (:meth:`SafetyGate.check`): the speed, acceleration, altitude and area
bounds, the inflated obstacle raster cell by cell (:func:`ecaaf.planning.trajectory.trajectory_violation`),
and the part flown before the next replan (plus braking) inside observed space
(:meth:`SafetyGate.unobserved_prefix`). A rejected plan falls back to the shifted previous plan
if it passes the same checks, else to braking to hover at maximum deceleration
(:meth:`SafetyGate.fallback`, :meth:`SafetyGate.brake`).
"""

from __future__ import annotations

import math

import numpy as np

from ecaaf.config import PlanningConfig, UavConfig
from ecaaf.planning.context import ReplanContext
from ecaaf.planning.mpc import MpcSolution, SolveStats, StageData
from ecaaf.planning.raster import FloatArray, eroded_at, sample_parabolas
from ecaaf.planning.trajectory import (
    Plan,
    axes_leaving_area,
    braking_accels,
    shifted_accels,
    simulate,
    trajectory_violation,
)

__all__ = ["SafetyGate"]


class SafetyGate:
    """The checks every plan passes before it is flown, and the fallbacks when one fails.

    ``planning``: the safety margin's raster is passed per step (:class:`ReplanContext`); from
    the config it reads the replanning period and the solver time budget. ``uav``: the bounds.
    ``dt_s``, ``stages``: the MPC's stage length and horizon.
    """

    def __init__(self, planning: PlanningConfig, uav: UavConfig, dt_s: float, stages: int) -> None:
        self.planning, self.uav = planning, uav
        self.dt, self.N = dt_s, stages

    def check(self, sol: MpcSolution, data: StageData, ctx: ReplanContext) -> tuple[Plan | None, str]:
        """The solution as a plan if its exact re-simulation passes the safety gate, else
        ``(None, why)``.

        An unconverged iterate (fatrop at ``max_iter``: near corners and with a warm start far
        from the new optimum) is flown too when it is finite and passes the same exact checks
        as a converged one: safety is the gate's verdict, never the solver's status; an
        unconverged plan is only less optimal, and the next replan improves on it.
        """
        if not np.all(np.isfinite(sol.accel_mps2)):
            return None, f"solver failed ({sol.stats.status})"
        if self.planning.enforce_time_budget and sol.stats.wall_s > self.planning.solver_time_budget_s:
            return None, f"solve took {sol.stats.wall_s * 1e3:.0f} ms > budget"
        pos, vel = simulate(ctx.p0, ctx.v0, sol.accel_mps2, self.dt)
        enforced = data.speed_limit_mps
        why = self.violation(pos, vel, sol.accel_mps2, ctx.infl, ctx.belief.cell_m, enforced)
        why = why or self.unobserved_prefix(ctx, pos, vel, sol.accel_mps2)
        if why:
            return None, (why if sol.stats.success else f"solver failed ({sol.stats.status}); {why}")
        note = ctx.note
        if not sol.stats.success:
            note = "; ".join(
                x for x in (note, f"unconverged ({sol.stats.status}), passed the safety gate") if x
            )
        plan = Plan(
            t0_s=ctx.t_s,
            dt_s=self.dt,
            position_m=pos,
            velocity_mps=vel,
            accel_mps2=sol.accel_mps2,
            source="mpc",
            safe=True,
            reason=note,
            time_to_go_s=ctx.ttg,
            field_wall_s=ctx.field_wall,
            stats=sol.stats,
            speed_limit_mps=enforced,
        )
        return plan, ""

    def unobserved_prefix(self, ctx: ReplanContext, pos: FloatArray, vel: FloatArray, acc: FloatArray) -> str:
        """Why the part of a plan flown before the next replan, plus braking, is not in observed
        space ("" when it is, or when the belief has no ``observed_mask``); where it enters
        unobserved space is recorded in ``ctx.unobserved_at_m``.

        Unknown cells are free for the field and the far horizon (optimistic, paper Sec. IV-C),
        but the UAV must not *enter* one: the camera maps what lies ahead before the UAV gets
        there, so an unknown cell next to observed ground is usually the unseen wall that
        occludes it (a wall mapped only as ground in front of it). Skipped while the UAV itself
        is next to unknown cells (it must be able to move off).
        """
        belief = ctx.belief
        mask = getattr(belief, "observed_mask", None)
        if mask is None:
            return ""
        obs = np.ascontiguousarray(mask, dtype=bool)
        c = belief.cell_m
        speed = float(np.linalg.norm(vel[0]))
        horizon = self.planning.replan_period_s + speed / self.uav.max_accel_mps2 + self.dt
        n = min(self.N, max(1, math.ceil(horizon / self.dt)))
        path = sample_parabolas(pos[: n + 1], vel[: n + 1], acc[:n], self.dt, 0.5 * c)
        ix = np.clip((path[:, 0] // c).astype(np.intp), 0, obs.shape[0] - 1)
        iy = np.clip((path[:, 1] // c).astype(np.intp), 0, obs.shape[1] - 1)
        # Observed and all four edge neighbours observed (one erosion), at the path's cells only.
        ok = eroded_at(obs, ix, iy)
        if not ok[0] or ok.all():
            return ""
        q = path[int(np.argmin(ok))]
        ctx.unobserved_at_m = q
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
        """Why a trajectory is unsafe against the raster and the bounds ("" when it passes)."""
        return trajectory_violation(pos, vel, acc, self.dt, self.uav, infl, cell_m, speed_limit_mps)

    def fallback(self, ctx: ReplanContext, why: str, stats: SolveStats | None) -> Plan:
        """The shifted previous plan, ending in a brake, if it passes the gate; else :meth:`brake`."""
        p0, v0 = ctx.p0, ctx.v0
        head = shifted_accels(ctx.prev, ctx.t_s, p0, v0, self.uav.max_accel_mps2)
        if head is not None and head.shape[0] > 0:
            _, hv = simulate(p0, v0, head, self.dt)
            acc = np.vstack(
                [head, braking_accels(hv[-1], self.N - head.shape[0], self.dt, self.uav.max_accel_mps2)]
            )
            pos, vel = simulate(p0, v0, acc, self.dt)
            if not (
                self.violation(pos, vel, acc, ctx.infl, ctx.belief.cell_m)
                or self.unobserved_prefix(ctx, pos, vel, acc)
            ):
                return self._plan(ctx, pos, vel, acc, source="shifted", safe=True, reason=why, stats=stats)
        return self.brake(ctx, why, stats)

    def brake(
        self,
        ctx: ReplanContext,
        why: str,
        stats: SolveStats | None,
        unreachable: bool = False,
        stalled: bool = False,
    ) -> Plan:
        """Braking to hover at maximum deceleration from the measured state; ``unreachable`` or
        ``stalled``: the mission should end (``why`` says why; see :class:`Plan`).

        Braking along ``-v`` (vertical first) from a plan that runs along the area's edge with
        a small outward velocity drifted out of the area before it stopped (the MPC's plans may
        touch the edge: the area bound has no margin); then the components heading out of the
        area are braked first, with the vertical one.
        """
        a_max = self.uav.max_accel_mps2
        acc = braking_accels(ctx.v0, self.N, self.dt, a_max)
        pos, vel = simulate(ctx.p0, ctx.v0, acc, self.dt)
        cell = ctx.belief.cell_m
        area = (ctx.infl.shape[0] * cell, ctx.infl.shape[1] * cell)
        out = axes_leaving_area(pos, area)
        if out:
            acc = braking_accels(ctx.v0, self.N, self.dt, a_max, first_axes=(*out, 2))
            pos, vel = simulate(ctx.p0, ctx.v0, acc, self.dt)
        unsafe = self.violation(pos, vel, acc, ctx.infl, ctx.belief.cell_m)
        reason = why + (f"; braking path unsafe: {unsafe}" if unsafe else "")
        return self._plan(
            ctx,
            pos,
            vel,
            acc,
            source="brake",
            safe=not unsafe,
            reason=reason,
            stats=stats,
            unreachable=unreachable,
            stalled=stalled,
        )

    def _plan(
        self,
        ctx: ReplanContext,
        pos: FloatArray,
        vel: FloatArray,
        acc: FloatArray,
        *,
        source: str,
        safe: bool,
        reason: str,
        stats: SolveStats | None,
        unreachable: bool = False,
        stalled: bool = False,
    ) -> Plan:
        """A fallback plan of this step (no enforced per-stage speed limits: no MPC solution)."""
        return Plan(
            t0_s=ctx.t_s,
            dt_s=self.dt,
            position_m=pos,
            velocity_mps=vel,
            accel_mps2=acc,
            source=source,
            safe=safe,
            reason=reason,
            time_to_go_s=ctx.ttg,
            field_wall_s=ctx.field_wall,
            stats=stats,
            unreachable=unreachable,
            stalled=stalled,
        )
