"""Warm start and per-stage data of the online planner's MPC.

The warm start is the previous solution's path from the stage the UAV has reached (a braking
plan: braking re-simulated from the measured state), its tail extended by following ``-grad T``
(:func:`warm_start`, :func:`rollout`); the per-stage NLP data (speed limits floored by braking,
collision margins, NLoS fade, cone models of ``T``, the nearest boxes) come from it
(:func:`stage_data`). All take the step's :class:`~ecaaf.planning.context.ReplanContext` and
the mission's fixed :class:`Horizon`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ecaaf.config import PlanningConfig, UavConfig
from ecaaf.planning.belief import PlannerBelief
from ecaaf.planning.context import ReplanContext
from ecaaf.planning.field import TimeToGoField
from ecaaf.planning.mpc import MpcSettings, StageData
from ecaaf.planning.raster import FloatArray, margin_cells
from ecaaf.planning.safety import face_distance_m, nearest_boxes
from ecaaf.planning.trajectory import braking_accels, shifted_accels, simulate

__all__ = ["Horizon", "rollout", "stage_data", "warm_start"]

#: A warm start: positions (N+1, 3), velocities (N+1, 3), accelerations (N, 3).
Guess = tuple[FloatArray, FloatArray, FloatArray]


@dataclass(frozen=True, eq=False)
class Horizon:
    """What every warm start of a mission is made for: the MPC's ``stages`` of ``dt_s``, the
    UAV's bounds, the area and the destination, and two of the planner's speed knobs
    (:class:`ecaaf.planning.planner.OnlinePlanner`'s ``speed_floor_mps`` and
    ``current_limit_horizon_s``)."""

    stages: int
    dt_s: float
    uav: UavConfig
    area_m: tuple[float, float]
    goal_m: FloatArray
    speed_floor_mps: float
    current_limit_horizon_s: float


def rollout(
    h: Horizon,
    belief: PlannerBelief,
    fld: TimeToGoField,
    p0: FloatArray,
    v0: FloatArray,
    n: int,
    k0: int = 0,
    current_limit: float | None = None,
) -> Guess:
    """Follow ``-grad T`` at 90 % of the predicted speed limit and of ``a_max``, ``n`` stages
    from ``(p0, v0)`` (stage ``k0`` of the horizon).

    The 10 % keeps the warm start strictly inside the speed and acceleration constraints:
    a start on their boundary cost both solvers 40+ iterations from rest.
    """
    u, dt = h.uav, h.dt_s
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
        if current_limit is not None and (k0 + k + 1) * dt <= h.current_limit_horizon_s + 1e-9:
            vlim = min(vlim, max(current_limit, h.speed_floor_mps))  # as in stage_data
        to_goal = h.goal_m - p[k]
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


def warm_start(ctx: ReplanContext, h: Horizon) -> Guess:
    """The MPC's warm start from the measured state: the previous plan's path from the stage
    reached, then :func:`rollout` to the end of the horizon.

    The head is the previous plan's own path, not its accelerations re-simulated from the
    measured state: the mission flies a plan slowed along its path, and a plan's decelerations
    applied to the lower measured speed turn into reverse flight, which the MPC then follows
    away from the goal, replan after replan. The MPC retimes this path from the measured state
    (``MpcSettings.warm_start = "retimed"``). A braking plan's head, and a cold start, are
    braking from the measured velocity (:func:`ecaaf.planning.trajectory.shifted_accels`).
    """
    p0, v0, prev = ctx.p0, ctx.v0, ctx.prev
    N, dt, a_max = h.stages, h.dt_s, h.uav.max_accel_mps2
    head = shifted_accels(prev, ctx.t_s, p0, v0, a_max)
    cold = head is None or head.shape[0] == 0
    if head is None or cold:
        # Cold start: brake to hover. A -grad T rollout as the first guess left fatrop without
        # convergence (100+ iterations) on the injected-failure scene; from hover it takes ~30.
        head = braking_accels(v0, N, dt, a_max)
    if cold or prev is None or prev.source == "brake":
        hp, hv = simulate(p0, v0, head, dt)
    else:
        shift = prev.accel_mps2.shape[0] - head.shape[0]
        hp = np.array(prev.position_m[shift:], dtype=float)
        hv = np.array(prev.velocity_mps[shift:], dtype=float)
        hp[0], hv[0] = p0, v0
    tp, tv, ta = rollout(
        h, ctx.belief, ctx.field, hp[-1], hv[-1], N - head.shape[0], head.shape[0], ctx.current_limit_mps
    )
    return np.vstack([hp, tp[1:]]), np.vstack([hv, tv[1:]]), np.vstack([head, ta])


def stage_data(
    ctx: ReplanContext,
    warm_p: FloatArray,
    warm_v: FloatArray,
    h: Horizon,
    planning: PlanningConfig,
    settings: MpcSettings,
    field_nlos_weight: float,
) -> StageData:
    """The NLP's per-stage data from the warm start (see :mod:`ecaaf.planning.mpc`).

    ``field_nlos_weight``: the NLoS weight the field was solved with (its march speed is the
    speed over ``1 + w n``). The B = ``settings.max_buildings`` boxes nearest to the warm start
    are the MPC's.
    """
    belief, fld, p0, v0 = ctx.belief, ctx.field, ctx.p0, ctx.v0
    margin_m, current_limit = ctx.margin_m, ctx.current_limit_mps
    u, dt, N = h.uav, h.dt_s, h.stages
    k = np.arange(1, N + 1)
    warm = warm_p[1:]
    # NLoS probes: each warm-start point and its 6 neighbours one field cell away.
    step = fld.grid.xy_step_m
    offsets = np.vstack([np.zeros(3), step * np.eye(3), -step * np.eye(3)])  # (7, 3)
    probe = warm[None, :, :] + offsets[:, None, :]
    probe[..., :2] = np.clip(probe[..., :2], 0.0, np.array(h.area_m))
    probe[..., 2] = np.clip(probe[..., 2], u.min_altitude_m, u.max_altitude_m)
    span = np.maximum(np.stack([probe[1 + i, :, i] - probe[4 + i, :, i] for i in range(3)], axis=1), 1e-9)

    def central(f: FloatArray) -> FloatArray:
        return np.stack([(f[1 + i] - f[4 + i]) / span[:, i] for i in range(3)], axis=1)

    # Speed limit per stage: the belief's lowest at the warm-start point and at its neighbours
    # one stage before and after (a linearised, clipped model of it inside the NLP was tried and
    # measured worse: median 58 vs 21 fatrop iterations and 27 of 56 steps in fallback on the
    # random-city test). The limit binds a stage, not a place: with the warm point's own limit
    # alone, a plan one stage behind its warm start crossed a slow band under the next stage's
    # higher limit; the next warm start, capped at the band, then fell behind again, and the
    # plan that always waits one stage was a fixed point (the UAV hovered until the stall window
    # ran out). With the neighbours' limits too, crossing a stage later gains nothing.
    at = np.clip(
        np.nan_to_num(np.asarray(belief.predicted_speed_limit_mps(warm_p), dtype=float)), 0, u.max_speed_mps
    )
    ends = np.concatenate([at, at[-1:]])  # the last stage has no successor: its own point twice
    sp = np.minimum(np.minimum(ends[:-2], ends[1:-1]), ends[2:])
    if current_limit is not None and np.isfinite(current_limit):
        first = k * dt <= h.current_limit_horizon_s + 1e-9
        sp = np.where(first, np.minimum(sp, max(float(current_limit), h.speed_floor_mps)), sp)
    # Floor by what braking at 80 % of a_max allows, so the first stages stay strictly
    # feasible from the measured speed (at 100 % the NLP sits on its acceleration bound).
    floor = np.maximum(float(np.linalg.norm(v0)) - 0.8 * u.max_accel_mps2 * k * dt, 0.0) + 1e-3
    vlim = np.maximum(sp, floor)
    # Stage k's parabola is within (dt/4) * max(|v_k|, |v_k+1|) of a checked sample.
    v_start = np.concatenate([[float(np.linalg.norm(v0))], vlim[:-1]])
    base = margin_cells(margin_m, belief.cell_m) * belief.cell_m
    margin = base + np.maximum(v_start, vlim) * dt / 4 + 0.25
    boxes = ctx.boxes
    clear = float(face_distance_m(boxes, p0[None]).min()) if boxes.shape[0] else np.inf
    if clear < margin[0] + 1.0:
        # Close to a box (escaping a newly mapped building, or a time-scaled path that ran
        # along the margin): the margins ramp up from the current clearance at the rate a
        # lateral acceleration of 0.4 a_max allows, so the first stages stay feasible.
        ramp = clear - 0.05 + 0.4 * u.max_accel_mps2 * ((k - 0.5) * dt) ** 2
        if margin_m < planning.safety_margin_m:
            ramp = np.maximum(ramp, base)
        margin = np.minimum(margin, ramp)
    # NLoS fade near the goal (see the mpc module): f = min(1, (1 + rho) T / (w N dt)).
    w = max(planning.nlos_weight, 1e-9)
    ttg_warm = fld.query(warm)[0]
    fade = np.clip((1 + settings.progress_weight) * ttg_warm / (w * N * dt), 0.0, 1.0)
    carrot, carrot_t, carrot_s = fld.carrots(
        warm,
        settings.carrot_lookahead_m,
        0.5 * step,
        # The field's march speed is the speed over 1 + w n (see timetogo), down to floor / (1 + w).
        (h.speed_floor_mps / (1.0 + field_nlos_weight), u.max_speed_mps),
        (ctx.infl, belief.cell_m),
    )
    n = np.clip(np.nan_to_num(np.asarray(belief.predicted_nlos(probe), dtype=float)), 0.0, 1.0)
    x0 = np.concatenate([p0, v0])
    near = nearest_boxes(boxes, np.vstack([p0[None], warm_p]), settings.max_buildings)
    return StageData(
        x0=x0,
        speed_limit_mps=vlim,
        margin_m=margin,
        nlos_fade=fade,
        boxes=near,
        carrot_m=carrot,
        carrot_time_s=carrot_t,
        carrot_speed_mps=carrot_s,
        nlos_ref=n[0],
        nlos_grad_per_m=central(n),
        nlos_at_m=warm.copy(),
    )
