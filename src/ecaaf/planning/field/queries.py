"""Compiled loops of the time-to-go field's queries: descent along ``-grad T`` and the carrots.

Both walk a few dozen points a few dozen steps along ``-grad T``, each step in the mean of the
unit descent directions at the point and at the point a plain step reaches (a Heun step,
:func:`descent_step`): the gradient of the trilinear ``T`` jumps at every cell face, and in a
corridor one field cell wide (``T`` a V across it) a plain step crossed the valley floor at
every step and advanced a tenth of its length; the two directions' cross components cancel
there and the walk follows the floor. Vectorised numpy paid its
per-call overhead at every step (~10 ms per replanning step, 10-15 % of a mission's wall time).
The kernels evaluate, operation by operation, the same IEEE double expressions as
:meth:`ecaaf.planning.field.TimeToGoField.query` (trilinear value and gradient, the point
clamped into the grid of cell centres) and :func:`ecaaf.planning.raster.segments_clear`
(``numpy.linspace`` samples, ``collision_mask``'s cell lookup), so the results are the same
bits (tested against the vectorised formulas). Norms are ``sqrt((x^2 + y^2) + z^2)``, the
order ``numpy.linalg.norm(axis=1)`` sums in.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from ecaaf.planning.raster import point_hit


@numba.njit(cache=True, inline="always")
def _clamp(v: float, lo: float, hi: float) -> float:
    return min(max(v, lo), hi)


@numba.njit(cache=True, inline="always")
def _cell(u: float, top: int) -> int:
    return min(max(math.floor(u), 0), top)


@numba.njit(cache=True)
def trilinear(
    T: NDArray[np.float64], lo: NDArray[np.float64], st: NDArray[np.float64], px: float, py: float, pz: float
) -> tuple[float, float, float, float]:
    """``T`` and its gradient at a point already clamped into the grid (``TimeToGoField.query``)."""
    ux = (px - lo[0]) / st[0]
    uy = (py - lo[1]) / st[1]
    uz = (pz - lo[2]) / st[2]
    i = _cell(ux, T.shape[0] - 2)
    j = _cell(uy, T.shape[1] - 2)
    l = _cell(uz, T.shape[2] - 2)
    return _trilinear_at(T, st, ux - i, uy - j, uz - l, i, j, l)


@numba.njit(cache=True, inline="always")
def _trilinear_at(
    T: NDArray[np.float64], st: NDArray[np.float64], fx: float, fy: float, fz: float, i: int, j: int, l: int
) -> tuple[float, float, float, float]:
    """Value and gradient of the trilinear interpolant at fractions ``f`` in cell (i, j, l)."""
    c0, c1 = T[i, j, l], T[i, j, l + 1]
    c2, c3 = T[i, j + 1, l], T[i, j + 1, l + 1]
    c4, c5 = T[i + 1, j, l], T[i + 1, j, l + 1]
    c6, c7 = T[i + 1, j + 1, l], T[i + 1, j + 1, l + 1]
    z00, z01 = c0 + fz * (c1 - c0), c2 + fz * (c3 - c2)
    z10, z11 = c4 + fz * (c5 - c4), c6 + fz * (c7 - c6)
    y0, y1 = z00 + fy * (z01 - z00), z10 + fy * (z11 - z10)
    val = y0 + fx * (y1 - y0)
    gx = (y1 - y0) / st[0]
    gy = ((1 - fx) * (z01 - z00) + fx * (z11 - z10)) / st[1]
    d0, d1, d2, d3 = c1 - c0, c3 - c2, c5 - c4, c7 - c6
    gz = ((1 - fx) * ((1 - fy) * d0 + fy * d1) + fx * ((1 - fy) * d2 + fy * d3)) / st[2]
    return val, gx, gy, gz


@numba.njit(cache=True)
def descent_step(
    T: NDArray[np.float64],
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
    st: NDArray[np.float64],
    px: float,
    py: float,
    pz: float,
    step_m: float,
) -> tuple[float, float, float, bool]:
    """The unit direction of one descent step from a point clamped into the grid, and whether
    to take it: the mean of ``-grad T / |grad T|`` at the point and at the point one plain step
    of ``step_m`` reaches (the plain direction where the gradient vanishes there). No step where
    the gradient vanishes at the point, or where the two directions cancel (a floor with no
    fall along it: a minimum of the walk)."""
    _, gx, gy, gz = trilinear(T, lo, st, px, py, pz)
    gn = math.sqrt((gx * gx + gy * gy) + gz * gz)
    if gn <= 1e-9:
        return 0.0, 0.0, 0.0, False
    ax, ay, az = -gx / gn, -gy / gn, -gz / gn
    qx = _clamp(px + ax * step_m, lo[0], hi[0])
    qy = _clamp(py + ay * step_m, lo[1], hi[1])
    qz = _clamp(pz + az * step_m, lo[2], hi[2])
    _, hx, hy, hz = trilinear(T, lo, st, qx, qy, qz)
    hn = math.sqrt((hx * hx + hy * hy) + hz * hz)
    if hn <= 1e-9:
        return ax, ay, az, True
    sx, sy, sz = ax - hx / hn, ay - hy / hn, az - hz / hn
    sn = math.sqrt((sx * sx + sy * sy) + sz * sz)
    if sn <= 1e-6:
        return 0.0, 0.0, 0.0, False
    return sx / sn, sy / sn, sz / sn, True


@numba.njit(cache=True, inline="always")
def _dist(ax: float, ay: float, az: float, bx: float, by: float, bz: float) -> float:
    dx, dy, dz = ax - bx, ay - by, az - bz
    return math.sqrt((dx * dx + dy * dy) + dz * dz)


@numba.njit(cache=True)
def query_points(
    T: NDArray[np.float64],
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
    st: NDArray[np.float64],
    pts: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``TimeToGoField.query`` of points (n, 3): ``T`` (n,) and its gradient (n, 3), each point
    clamped into the grid. A NaN coordinate gives what the vectorised form gives (cell 0 on
    that axis, a NaN fraction)."""
    n = pts.shape[0]
    val = np.empty(n)
    grad = np.empty((n, 3))
    u = np.empty(3)
    cell = np.empty(3, dtype=np.int64)
    for q in range(n):
        for k in range(3):
            c = pts[q, k]
            if c < lo[k]:
                c = lo[k]
            elif c > hi[k]:
                c = hi[k]
            u[k] = (c - lo[k]) / st[k]
            cell[k] = 0 if math.isnan(u[k]) else _cell(u[k], T.shape[k] - 2)
        i, j, l = cell[0], cell[1], cell[2]
        val[q], grad[q, 0], grad[q, 1], grad[q, 2] = _trilinear_at(
            T, st, u[0] - i, u[1] - j, u[2] - l, i, j, l
        )
    return val, grad


@numba.njit(cache=True)
def descent_path(
    T: NDArray[np.float64],
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
    st: NDArray[np.float64],
    p0: NDArray[np.float64],
    goal: NDArray[np.float64],
    n_steps: int,
    step_m: float,
) -> NDArray[np.float64]:
    """Points (k, 3) of successive :func:`descent_step` steps from ``p0`` (``TimeToGoField.descent_path``)."""
    out = np.empty((n_steps + 1, 3))
    px, py, pz = _clamp(p0[0], lo[0], hi[0]), _clamp(p0[1], lo[1], hi[1]), _clamp(p0[2], lo[2], hi[2])
    out[0, 0], out[0, 1], out[0, 2] = px, py, pz
    m = 1
    for _ in range(n_steps):
        if _dist(px, py, pz, goal[0], goal[1], goal[2]) <= step_m:
            break
        dx, dy, dz, ok = descent_step(T, lo, hi, st, px, py, pz, step_m)
        if not ok:
            break
        px = _clamp(px + dx * step_m, lo[0], hi[0])
        py = _clamp(py + dy * step_m, lo[1], hi[1])
        pz = _clamp(pz + dz * step_m, lo[2], hi[2])
        out[m, 0], out[m, 1], out[m, 2] = px, py, pz
        m += 1
    return out[:m].copy()


@numba.njit(cache=True)
def _in_sight(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    n: int,
    samples: int,
    infl: NDArray[np.float64],
    cell_m: float,
) -> bool:
    """``segments_clear`` for segment n, sampled at ``linspace(0, 1, samples + 1)``."""
    step = 1.0 / samples
    for s in range(samples + 1):
        t = 1.0 if s == samples else s * step + 0.0
        x = a[n, 0] + (b[n, 0] - a[n, 0]) * t
        y = a[n, 1] + (b[n, 1] - a[n, 1]) * t
        z = a[n, 2] + (b[n, 2] - a[n, 2]) * t
        if point_hit(x, y, z, infl, cell_m):
            return False
    return True


@numba.njit(cache=True)
def _at_goal(
    start: NDArray[np.float64],
    p: NDArray[np.float64],
    q: int,
    goals: NDArray[np.float64],
    step_m: float,
    goal_radius_m: float,
    sight: bool,
    infl: NDArray[np.float64],
    cell_m: float,
    length: NDArray[np.float64],
) -> bool:
    """Whether walk ``q`` ends at the goal (see :func:`carrots`). Within ``step_m`` it stops
    where it is (the caller puts its apex on the goal, its length unchanged); inside the goal
    ball, with the goal in sight, its point becomes the goal and the straight rest of the way is
    added to its length."""
    d = _dist(p[q, 0], p[q, 1], p[q, 2], goals[0, 0], goals[0, 1], goals[0, 2])
    if d <= step_m:
        return True
    if d > goal_radius_m:
        return False
    if sight:
        reach = _dist(start[q, 0], start[q, 1], start[q, 2], goals[0, 0], goals[0, 1], goals[0, 2])
        if not _in_sight(start[q : q + 1], goals, 0, max(1, math.ceil(reach / (0.5 * cell_m))), infl, cell_m):
            return False
    p[q, 0], p[q, 1], p[q, 2] = goals[0, 0], goals[0, 1], goals[0, 2]
    length[q] += d
    return True


@numba.njit(cache=True)
def carrots(
    T: NDArray[np.float64],
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
    st: NDArray[np.float64],
    points: NDArray[np.float64],
    goal: NDArray[np.float64],
    n_steps: int,
    step_m: float,
    infl: NDArray[np.float64],
    cell_m: float,
    sight: bool,
    goal_radius_m: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """(apex (n, 3), path length to it, ``T`` at the start) of ``TimeToGoField.carrots``.

    A walk ends once it is within ``step_m`` of the goal (as before the goal ball counted: its
    length stays the walked one, so a stage already at the goal gets the steepest cone the
    speed bounds allow, which keeps the plan's end there), or within ``goal_radius_m`` (the
    field's goal ball, where ``T`` is the exact cone to the goal) with the goal in sight of the
    start (always without ``sight``): the apex is then the goal and the straight rest of the way
    counts in the path length.

    With ``sight`` the apex is the last descent point whose segment from the start is clear in
    ``infl`` (the first step always); the sample count per step comes from the longest segment
    of all points, as in one vectorised ``segments_clear`` call.
    """
    n = points.shape[0]
    start = np.empty((n, 3))
    p = np.empty((n, 3))
    for q in range(n):
        for k in range(3):
            start[q, k] = _clamp(points[q, k], lo[k], hi[k])
            p[q, k] = start[q, k]
    t_start = np.empty(n)
    length = np.zeros(n)
    done = np.empty(n, dtype=np.bool_)
    goals = np.empty((1, 3))
    goals[0, 0], goals[0, 1], goals[0, 2] = goal[0], goal[1], goal[2]
    for q in range(n):
        t_start[q] = trilinear(T, lo, st, p[q, 0], p[q, 1], p[q, 2])[0]
        done[q] = _at_goal(start, p, q, goals, step_m, goal_radius_m, sight, infl, cell_m, length)
    best_p = p.copy()
    best_len = length.copy()
    sighted = np.ones(n, dtype=np.bool_)
    for k in range(n_steps):
        for q in range(n):
            if done[q]:
                continue
            dx, dy, dz, ok = descent_step(T, lo, hi, st, p[q, 0], p[q, 1], p[q, 2], step_m)
            if ok:
                p[q, 0] = _clamp(p[q, 0] + dx * step_m, lo[0], hi[0])
                p[q, 1] = _clamp(p[q, 1] + dy * step_m, lo[1], hi[1])
                p[q, 2] = _clamp(p[q, 2] + dz * step_m, lo[2], hi[2])
                length[q] += step_m
            done[q] = _at_goal(start, p, q, goals, step_m, goal_radius_m, sight, infl, cell_m, length)
        if sight:
            longest = 0.0
            for q in range(n):
                longest = max(
                    longest, _dist(p[q, 0], p[q, 1], p[q, 2], start[q, 0], start[q, 1], start[q, 2])
                )
            samples = max(1, math.ceil(longest / (0.5 * cell_m)))
            for q in range(n):
                if sighted[q] and (k == 0 or _in_sight(start, p, q, samples, infl, cell_m)):
                    best_p[q] = p[q]
                    best_len[q] = length[q]
                else:
                    sighted[q] = False
    if sight:
        return best_p, best_len, t_start
    return p, length, t_start


def _descent_step_py(
    T: NDArray[np.float64],
    lo: list[float],
    hi: list[float],
    st: list[float],
    top: list[int],
    p: list[float],
    step_m: float,
) -> list[float] | None:
    """:func:`descent_step` as scalar Python (the unit direction, or None: no step)."""

    def unit_descent(x: list[float]) -> tuple[list[float], float]:
        u = [(x[k] - lo[k]) / st[k] for k in range(3)]
        i = [min(max(math.floor(u[k]), 0), top[k]) for k in range(3)]
        fx, fy, fz = (u[k] - i[k] for k in range(3))
        c = T[i[0] : i[0] + 2, i[1] : i[1] + 2, i[2] : i[2] + 2]
        zz = c[:, :, 0] + fz * (c[:, :, 1] - c[:, :, 0])  # (2, 2)
        yy = zz[:, 0] + fy * (zz[:, 1] - zz[:, 0])  # (2,)
        d = c[:, :, 1] - c[:, :, 0]
        g = (
            float(yy[1] - yy[0]) / st[0],
            float((1 - fx) * (zz[0, 1] - zz[0, 0]) + fx * (zz[1, 1] - zz[1, 0])) / st[1],
            float((1 - fx) * ((1 - fy) * d[0, 0] + fy * d[0, 1]) + fx * ((1 - fy) * d[1, 0] + fy * d[1, 1]))
            / st[2],
        )
        n = math.sqrt((g[0] * g[0] + g[1] * g[1]) + g[2] * g[2])  # products: pow may differ by an ulp
        return [-v / n if n > 1e-9 else 0.0 for v in g], n

    a, gn = unit_descent(p)
    if gn <= 1e-9:
        return None
    q = [min(max(p[k] + a[k] * step_m, lo[k]), hi[k]) for k in range(3)]
    b, hn = unit_descent(q)
    if hn <= 1e-9:
        return a
    s = [a[k] + b[k] for k in range(3)]
    sn = math.sqrt((s[0] * s[0] + s[1] * s[1]) + s[2] * s[2])
    return None if sn <= 1e-6 else [v / sn for v in s]


def descent_path_py(
    T: NDArray[np.float64],
    grid: Any,
    goal_m: NDArray[np.float64],
    xyz_m: NDArray[np.float64],
    n_steps: int,
    step_m: float,
) -> NDArray[np.float64]:
    """The descent as a scalar Python loop on ``grid`` (a ``FieldGrid``): the reference
    :func:`descent_path` reproduces, and the fallback where ``math.dist`` decides."""
    g = grid
    ax = (g.x_m, g.y_m, g.z_m)
    lo = [float(a[0]) for a in ax]
    hi = [float(a[-1]) for a in ax]
    st = [float(a[1] - a[0]) for a in ax]
    top = [a.size - 2 for a in ax]
    gx_, gy_, gz_ = (float(v) for v in goal_m)
    p = [min(max(float(v), lo[k]), hi[k]) for k, v in enumerate(np.asarray(xyz_m, dtype=float).reshape(3))]
    out = [tuple(p)]
    for _ in range(n_steps):
        if math.dist(p, (gx_, gy_, gz_)) <= step_m:
            break
        d = _descent_step_py(T, lo, hi, st, top, p, step_m)
        if d is None:
            break
        p = [min(max(p[k] + d[k] * step_m, lo[k]), hi[k]) for k in range(3)]
        out.append(tuple(p))
    return np.asarray(out, dtype=float)
