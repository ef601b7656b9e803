"""Trajectories of the double-integrator UAV: the plan type, exact simulation, braking, the
previous plan shifted to the measured state, and the exact check of a trajectory against the
inflated raster and the bounds."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ecaaf.config import UavConfig
from ecaaf.planning.mpc import SolveStats
from ecaaf.planning.raster import FloatArray, collision_mask, sample_parabolas

#: Numerical tolerance of the bound checks (the solvers' constraint tolerance is ~1e-6).
BOUND_TOL = 1e-3


@dataclass(frozen=True)
class Plan:
    """A trajectory from ``t0_s``: stage k spans ``[t0 + k dt, t0 + (k+1) dt)`` with ``accel_mps2[k]``."""

    t0_s: float
    dt_s: float
    position_m: FloatArray  # (N+1, 3), exact double-integrator states
    velocity_mps: FloatArray  # (N+1, 3)
    accel_mps2: FloatArray  # (N, 3)
    source: str  # "mpc" | "shifted" | "brake"
    safe: bool  # passed the exact raster/bounds check against the belief
    reason: str  # why a fallback was used or why the mission ends ("" if none)
    time_to_go_s: float  # T at the measured position
    field_wall_s: float  # time spent computing the time-to-go field
    stats: SolveStats | None  # the MPC solve of this step (None when no solve was attempted)
    unreachable: bool = False  # the mission should end: no path to the destination in the belief
    speed_limit_mps: FloatArray | None = None  # (N,) per-stage limits the MPC enforced (mpc plans)
    #: The mission should end: the planner made no progress and found no new ground for its stall
    #: window although its field reaches the destination (a planner defect, not a verdict).
    stalled: bool = False

    @property
    def ends_mission(self) -> bool:
        """Whether the mission ends with this plan (``unreachable`` or ``stalled``)."""
        return self.unreachable or self.stalled

    def accel_at(self, t_s: float) -> FloatArray:
        """The commanded acceleration at time ``t_s``; 0 outside ``[t0, t0 + N dt)``.

        A plan spans the whole horizon (10 s) but is meant to be flown for one replanning period;
        the mission loop must call :meth:`OnlinePlanner.replan` again long before it runs out.
        """
        k = math.floor((t_s - self.t0_s) / self.dt_s + 1e-9)
        if k < 0 or k >= self.accel_mps2.shape[0]:
            return np.zeros(3)
        return np.asarray(self.accel_mps2[k], dtype=float)


#: How a plan that enters an inflated obstacle (or leaves the area) is named.
INFLATED_WHY = "path enters an inflated obstacle"


def simulate(p0: FloatArray, v0: FloatArray, accel: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
    """Exact double-integrator states (n+1, 3) under piecewise-constant accelerations (n, 3)."""
    n = accel.shape[0]
    p, v = np.empty((n + 1, 3)), np.empty((n + 1, 3))
    p[0], v[0] = p0, v0
    for k in range(n):
        p[k + 1] = p[k] + v[k] * dt + 0.5 * accel[k] * dt * dt
        v[k + 1] = v[k] + accel[k] * dt
    return p, v


def braking_accels(
    v0: FloatArray, n: int, dt: float, a_max: float, first_axes: tuple[int, ...] = (2,)
) -> FloatArray:
    """Maximum deceleration to hover: the velocity components of ``first_axes`` first (default
    the vertical one: the altitude bounds), with the whole budget, then the others with what is
    left. Each component only shrinks to 0 (no reversal), so a braking path's extreme along an
    axis is where it stops."""
    if tuple(first_axes) != (2,):
        return _braking_accels_first(v0, n, dt, a_max, tuple(first_axes))
    out, v = np.zeros((n, 3)), np.array(v0, dtype=float)
    for k in range(n):
        az = -np.sign(v[2]) * min(a_max, abs(v[2]) / dt)
        budget = math.sqrt(max(a_max**2 - az**2, 0.0))
        vh = float(np.hypot(v[0], v[1]))
        ah = min(budget, vh / dt)
        a = np.array([0.0, 0.0, az])
        if vh > 0:
            a[:2] = -v[:2] / vh * ah
        out[k] = a
        v = v + a * dt
    return out


def _braking_accels_first(
    v0: FloatArray, n: int, dt: float, a_max: float, first_axes: tuple[int, ...]
) -> FloatArray:
    """:func:`braking_accels` with any group of axes braked first."""
    first = np.zeros(3, dtype=bool)
    first[list(first_axes)] = True
    out, v = np.zeros((n, 3)), np.array(v0, dtype=float)
    for k in range(n):
        a = np.zeros(3)
        budget = a_max
        for group in (first, ~first):
            speed = float(np.linalg.norm(v[group]))
            if speed > 0 and budget > 0:
                mag = min(budget, speed / dt)
                a[group] = -v[group] / speed * mag
                budget = math.sqrt(max(budget**2 - mag**2, 0.0))
        out[k] = a
        v = v + a * dt
    return out


def axes_leaving_area(pos: FloatArray, area_m: tuple[float, float]) -> tuple[int, ...]:
    """The horizontal axes (0 = x, 1 = y) along which positions (n, 3) leave ``[0, size]``."""
    return tuple(i for i in (0, 1) if bool(np.any(pos[:, i] < 0.0)) or bool(np.any(pos[:, i] > area_m[i])))


def shifted_accels(
    prev: Plan | None, t_s: float, p0: FloatArray, v0: FloatArray, max_accel_mps2: float
) -> FloatArray | None:
    """The previous plan's accelerations from the stage the UAV has reached at ``t_s``, measured
    at ``(p0, v0)``; None when there is no plan to shift (none, or one that ended the mission).

    The mission flies plans time-scaled (slower than planned where the actual speed limit is
    lower), so the elapsed time overestimates the progress: the shift is the plan stage
    nearest to the measured position among those up to the elapsed time.

    A braking plan is braking *of its own initial velocity*: re-simulated from a measured
    velocity that the time scaling has already lowered, its decelerations overshoot into
    reverse flight, which then drifts on for the rest of the horizon (and a warm start made
    from it leads the MPC away from the goal). Its remaining stages are therefore braking from
    the measured velocity.
    """
    if prev is None or prev.ends_mission:
        return None
    elapsed = round((t_s - prev.t0_s) / prev.dt_s)
    n = prev.accel_mps2.shape[0]
    if elapsed < 0:
        return None
    last = min(elapsed, n - 1)
    d = np.linalg.norm(prev.position_m[: last + 1] - p0, axis=1)
    shift = int(np.argmin(d))
    if prev.source == "brake":
        return braking_accels(v0, n - shift, prev.dt_s, max_accel_mps2)
    return np.asarray(prev.accel_mps2[shift:], dtype=float)


def trajectory_violation(
    pos: FloatArray,
    vel: FloatArray,
    acc: FloatArray,
    dt_s: float,
    uav: UavConfig,
    inflated_m: FloatArray,
    cell_m: float,
    speed_limit_mps: FloatArray | None = None,
) -> str:
    """Why a trajectory is unsafe ("" when it passes): bounds, then the exact raster check along
    the double-integrator path sampled at most ``cell_m / 2`` apart."""
    if np.any(np.linalg.norm(acc, axis=1) > uav.max_accel_mps2 + BOUND_TOL):
        return "acceleration bound violated"
    speed = np.linalg.norm(vel[1:], axis=1)
    if np.any(speed > uav.max_speed_mps + BOUND_TOL):
        return "speed bound violated"
    if speed_limit_mps is not None and np.any(speed > speed_limit_mps + BOUND_TOL):
        return "predicted speed limit violated"
    path = sample_parabolas(pos, vel, acc, dt_s, 0.5 * cell_m)
    if np.any(path[:, 2] < uav.min_altitude_m - BOUND_TOL) or np.any(
        path[:, 2] > uav.max_altitude_m + BOUND_TOL
    ):
        return "altitude bound violated"
    hit = collision_mask(path, inflated_m, cell_m)
    if np.any(hit):
        q = path[int(np.argmax(hit))]
        return f"{INFLATED_WHY} or leaves the area at ({q[0]:.1f}, {q[1]:.1f}, {q[2]:.1f})"
    return ""
