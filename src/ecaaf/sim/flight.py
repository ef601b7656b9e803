"""Compiled per-step flight arithmetic of the mission loop (:meth:`ecaaf.sim.mission.Mission._fly`).

Two small computations run at every 0.1 s step and were ~0.4 s of a 6 s case-study mission in
numpy's per-call dispatch on 3-element arrays:

- **the plan's state at plan time tau** -- the exact double-integrator evolution of the plan's
  stage ``k = clip(floor(tau / dt), 0, N)`` (held at the plan's end):
  ``p = p_k + v_k r + 0.5 a_k r^2``, ``v = v_k + a_k r``, ``r = tau - k dt``;
- **stop before the unobserved** -- the plan's path is sampled at 81 plan times over the
  horizon from tau; along it, within ``reach_m`` of arc length, the first sample that the map
  does not prove free (altitude at or below the cell's upper bound, the UAV's own cell
  excepted) at arc length ``s`` caps the speed at ``sqrt(2 a_max max(s - margin, 0))``, the
  speed from which the UAV still stops with the safety margin to spare.

Both do the numpy version's operations in its order (linspace as numpy computes it, norms as
``sqrt((x^2 + y^2) + z^2)``, sequential cumulative sums; no fast-math), so the results are the
same bits: tests/sim/test_mission_fast_paths.py compares them with the numpy forms.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: Samples of the plan's path in the stop-before-unobserved check (over the whole horizon).
STOP_SAMPLES = 81


@numba.njit(cache=True, inline="always")
def _state(pos, vel, acc, dt, tau, out_p, out_v):
    n = acc.shape[0]
    kf = math.floor(tau / dt)
    kf = min(max(kf, 0.0), float(n))
    k = int(kf)
    if k >= n:
        for d in range(3):
            out_p[d] = pos[k, d]
            out_v[d] = vel[k, d]
        return
    r = tau - k * dt
    for d in range(3):
        a = acc[k, d]
        out_p[d] = pos[k, d] + vel[k, d] * r + 0.5 * a * r * r
        out_v[d] = vel[k, d] + a * r


@numba.njit(cache=True)
def plan_state(pos, vel, acc, dt, tau):
    """(position, velocity) (3,) of the plan ``(pos (N+1, 3), vel (N+1, 3), acc (N, 3), dt)`` at
    plan time ``tau`` (s from the plan's start)."""
    p, v = np.empty(3), np.empty(3)
    _state(pos, vel, acc, dt, float(tau), p, v)
    return p, v


@numba.njit(cache=True)
def stop_before_unobserved_mps(
    pos, vel, acc, dt, tau, reach_m, margin_m, a_max, upper_m, cell_m, size_x, size_y
):
    """The speed cap from the first unproven sample of the plan's path ahead: inf if none
    within ``reach_m``, NaN if the UAV's own position is not finite (for the caller to report).
    ``upper_m``: the map's upper bounds (nx, ny); ``size_x, size_y``: the map's extent (m)."""
    n = acc.shape[0]
    horizon = n * dt
    step = horizon / (STOP_SAMPLES - 1)
    nx, ny = upper_m.shape
    p = np.empty(3)
    v = np.empty(3)
    prev = np.empty(3)
    arc = 0.0
    ix0 = iy0 = -1
    for q in range(STOP_SAMPLES):
        if q == STOP_SAMPLES - 1:
            y = horizon
        elif step == 0.0:
            y = (q / (STOP_SAMPLES - 1)) * horizon
        else:
            y = q * step
        _state(pos, vel, acc, dt, min(tau + y, horizon), p, v)
        if q == 0:
            if not (math.isfinite(p[0]) and math.isfinite(p[1])):
                return math.nan
        else:
            dx, dy, dz = p[0] - prev[0], p[1] - prev[1], p[2] - prev[2]
            arc += math.sqrt(dx * dx + dy * dy + dz * dz)
            if not arc <= reach_m:  # beyond reach (or a non-finite sample): nothing unproven ahead
                return math.inf
        x = min(max(p[0], 0.0), size_x)
        yy = min(max(p[1], 0.0), size_y)
        ix = min(int(x / cell_m), nx - 1)
        iy = min(int(yy / cell_m), ny - 1)
        if q == 0:
            ix0, iy0 = ix, iy
        elif p[2] <= upper_m[ix, iy] and not (ix == ix0 and iy == iy0):
            return math.sqrt(2 * a_max * max(arc - margin_m, 0.0))
        prev[0], prev[1], prev[2] = p[0], p[1], p[2]
    return math.inf


def fence_command(p_m, command_mps, lo_m, hi_m, max_speed_mps, max_accel_mps2):
    """A velocity command (3,) made flyable: its norm capped at ``max_speed_mps``, then each
    component heading toward a face of the box ``[lo_m, hi_m]`` (the area and the altitude
    band) capped at ``sqrt(2 a d)``, the speed from which the UAV brakes at ``max_accel_mps2``
    before the face ``d`` metres away. Pure numpy (three components, once per step)."""
    cmd = np.asarray(command_mps, dtype=np.float64).copy()
    speed = float(np.linalg.norm(cmd))
    if speed > max_speed_mps:
        cmd *= max_speed_mps / speed
    p = np.asarray(p_m, dtype=np.float64)
    up = np.sqrt(2.0 * max_accel_mps2 * np.maximum(np.asarray(hi_m) - p, 0.0))
    down = np.sqrt(2.0 * max_accel_mps2 * np.maximum(p - np.asarray(lo_m), 0.0))
    return np.clip(cmd, -down, up)


@numba.njit(cache=True)
def command_plan(p0, v0, command, a_max, dt, n):
    """The plan (positions (n+1, 3), velocities (n+1, 3), accelerations (n, 3)) that steers the
    velocity from ``v0`` toward ``command`` at most ``a_max`` (norm) per stage of ``dt`` and
    then holds it: the double integrator of :func:`plan_state`, exact at the stage ends."""
    pos = np.empty((n + 1, 3))
    vel = np.empty((n + 1, 3))
    acc = np.zeros((n, 3))
    for d in range(3):
        pos[0, d] = p0[d]
        vel[0, d] = v0[d]
    for k in range(n):
        dx = command[0] - vel[k, 0]
        dy = command[1] - vel[k, 1]
        dz = command[2] - vel[k, 2]
        gap = math.sqrt(dx * dx + dy * dy + dz * dz)
        scale = 0.0 if gap == 0.0 else min(a_max, gap / dt) / gap
        acc[k, 0], acc[k, 1], acc[k, 2] = dx * scale, dy * scale, dz * scale
        for d in range(3):
            pos[k + 1, d] = pos[k, d] + vel[k, d] * dt + 0.5 * acc[k, d] * dt * dt
            vel[k + 1, d] = vel[k, d] + acc[k, d] * dt
    return pos, vel, acc
