"""Hand-built scenes and an independent safety check for the planning tests."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np

from ecaaf.config import PlanningConfig, UavConfig
from ecaaf.planning.belief import FunctionBelief, PlannerBelief
from ecaaf.planning.context import ReplanContext
from ecaaf.planning.planner import OnlinePlanner, Plan


def const_belief(heights_m: np.ndarray, speed_mps: float, cell_m: float = 1.0) -> FunctionBelief:
    return FunctionBelief(
        cell_m,
        np.asarray(heights_m, dtype=float),
        lambda p: np.full(p.shape[:-1], speed_mps),
        lambda p: np.zeros(p.shape[:-1]),
    )


def inside_inflated_boxes(points: np.ndarray, boxes: np.ndarray, margin_m: float) -> np.ndarray:
    """Continuous geometry, independent of the raster code: inside any box grown by the margin."""
    p = points[:, None, :]
    b = boxes[None, :, :]
    inside = (
        (p[..., 0] > b[..., 0] - margin_m)
        & (p[..., 0] < b[..., 2] + margin_m)
        & (p[..., 1] > b[..., 1] - margin_m)
        & (p[..., 1] < b[..., 3] + margin_m)
        & (p[..., 2] < b[..., 4] + margin_m)
    )
    return np.asarray(inside.any(axis=1))


def flown_points(plan: Plan, step_s: float = 0.02) -> np.ndarray:
    """Re-integrate the plan's accelerations (independently of the planner) on a fine clock."""
    pts = []
    p, v = plan.position_m[0].copy(), plan.velocity_mps[0].copy()
    for a in plan.accel_mps2:
        for _ in range(round(plan.dt_s / step_s)):
            p = p + v * step_s + 0.5 * a * step_s**2
            v = v + a * step_s
            pts.append(p.copy())
    return np.array(pts)


def assert_plan_safe(
    plan: Plan, boxes: np.ndarray, margin_m: float, uav: UavConfig, area_m: tuple[float, float]
) -> None:
    acc = np.linalg.norm(plan.accel_mps2, axis=1)
    assert acc.max() <= uav.max_accel_mps2 + 1e-3, acc.max()
    speed = np.linalg.norm(plan.velocity_mps, axis=1)
    assert speed[1:].max() <= uav.max_speed_mps + 1e-3, speed.max()
    pts = flown_points(plan)
    assert pts[:, 2].min() >= uav.min_altitude_m - 1e-3 and pts[:, 2].max() <= uav.max_altitude_m + 1e-3
    assert pts[:, 0].min() >= 0 and pts[:, 0].max() <= area_m[0] and pts[:, 1].min() >= 0
    assert pts[:, 1].max() <= area_m[1]
    hit = inside_inflated_boxes(pts, boxes, margin_m)
    assert not hit.any(), pts[hit][:3]
    # The planner's own trajectory agrees with the independent integration.
    np.testing.assert_allclose(pts[round(plan.dt_s / 0.02) - 1], plan.position_m[1], atol=1e-6)


def fly(
    planner: OnlinePlanner, belief: object, start_m: np.ndarray, steps: int, on_plan=None
) -> tuple[np.ndarray, list[Plan]]:
    """Closed loop: replan every replan_period_s, fly the plan's accelerations exactly."""
    p, v, t = np.asarray(start_m, dtype=float), np.zeros(3), 0.0
    period = planner.planning.replan_period_s
    path, plans = [p.copy()], []
    for _ in range(steps):
        plan = planner.replan(belief, p, v, t)  # type: ignore[arg-type]
        plans.append(plan)
        if on_plan is not None:
            on_plan(plan)
        if plan.ends_mission:
            break
        n = round(period / plan.dt_s)
        p, v = plan.position_m[n].copy(), plan.velocity_mps[n].copy()
        t += period
        path.append(p.copy())
        if np.linalg.norm(p - planner.goal_m) < 3.0:
            break
    return np.array(path), plans


class FakeRadioMap:
    """Radio map stand-in: LoS with high capacity inside a y-band (the corridor), NLoS elsewhere."""

    def __init__(self, band_y_m: tuple[float, float], cap_los_bps: float, cap_nlos_bps: float) -> None:
        self.band, self.cap_los, self.cap_nlos = band_y_m, cap_los_bps, cap_nlos_bps
        self.updates: list[int] = []
        self.csi: list[object] = []

    def query(self, b: int, xyz: np.ndarray) -> SimpleNamespace:
        p = np.asarray(xyz, dtype=float)
        los = (p[..., 1] >= self.band[0]) & (p[..., 1] <= self.band[1])
        cap = np.where(los, self.cap_los, self.cap_nlos)
        return SimpleNamespace(
            state=np.where(los, 0, 2).astype(np.int8),
            gain_db=np.where(los, -80.0, -100.0) - 5 * b,
            capacity_bps=cap,
        )

    def update(self, explored: object, ix: np.ndarray, iy: np.ndarray) -> None:
        self.updates.append(len(np.asarray(ix)))

    def apply_csi(self, b: int, uav_xyz: np.ndarray, inferred_los: object) -> None:
        self.csi.append((b, inferred_los))


def small_planner(
    area_m: tuple[float, float],
    goal_m: np.ndarray,
    sections: dict[str, dict[str, Any]] | None = None,
    **planning: float,
) -> OnlinePlanner:
    """A planner with the default UAV; ``planning``: PlanningConfig fields, ``sections``: its
    ``field`` / ``mpc`` / ``safety`` sections' fields."""
    return OnlinePlanner(
        PlanningConfig.model_validate({**planning, **(sections or {})}),
        UavConfig(),
        area_m,
        np.asarray(goal_m, dtype=float),
    )


def replan_context(
    planner: OnlinePlanner,
    belief: PlannerBelief,
    p0: np.ndarray,
    v0: np.ndarray,
    t_s: float,
    prev: Plan | None,
) -> ReplanContext:
    """The context of a replanning step at ``(p0, v0, t_s)`` after ``prev``, on the planner's
    last field (for calling the warm start directly); no obstacles."""
    assert planner.field is not None
    return ReplanContext(
        p0=p0,
        v0=v0,
        t_s=t_s,
        belief=belief,
        infl=np.zeros_like(np.asarray(belief.obstacle_heights_m, dtype=float)),
        margin_m=planner.planning.safety_margin_m,
        boxes=np.zeros((0, 5)),
        field=planner.field,
        ttg=0.0,
        field_wall=0.0,
        note="",
        prev=prev,
    )
