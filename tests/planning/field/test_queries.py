"""The compiled descent and carrots reproduce the vectorised formulas bit for bit.

The references below are numpy implementations of ``TimeToGoField.carrots`` (Heun steps along
``-grad T``) (with
``segments_clear`` as its line-of-sight test; the walk ends at the goal inside the goal ball
when the goal is in sight) and the scalar descent loop.
"""

from __future__ import annotations

import numpy as np
import pytest

from ecaaf.planning.belief import FunctionBelief
from ecaaf.planning.field import FieldGrid, TimeToGoField, compute_time_to_go
from ecaaf.planning.field.queries import descent_path_py
from ecaaf.planning.raster import inflated_heights_m, segments_clear

MARGIN_M = 3.0


def _heun_directions(fld: TimeToGoField, p: np.ndarray, step_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Unit step directions (n, 3) and whether to step: the mean of the unit descent directions
    at the points and where a plain step takes them (``queries.descent_step``)."""

    def unit(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        _, g = fld.query(x)
        n = np.sqrt((g[:, 0] * g[:, 0] + g[:, 1] * g[:, 1]) + g[:, 2] * g[:, 2])
        return -g / np.where(n > 1e-9, n, 1.0)[:, None], n

    a, gn = unit(p)
    b, hn = unit(fld.grid.clamp(p + a * step_m))
    s = a + b
    sn = np.sqrt((s[:, 0] * s[:, 0] + s[:, 1] * s[:, 1]) + s[:, 2] * s[:, 2])
    d = np.where((hn > 1e-9)[:, None], s / np.where(sn > 1e-6, sn, 1.0)[:, None], a)
    ok = (gn > 1e-9) & ((hn <= 1e-9) | (sn > 1e-6))
    return d, ok


def _reference_carrots(fld: TimeToGoField, points_m, lookahead_m, step_m, speed_bounds_mps, clear=None):
    p = fld.grid.clamp(np.asarray(points_m, dtype=float).reshape(-1, 3))
    start = p.copy()
    t_start = fld.query(p)[0]
    length = np.zeros(p.shape[0])
    goal = fld.goal_m
    reach = max(step_m, fld.goal_radius_m)

    def at_goal(p, length, done):
        """Walks that end: within step_m (where they are), or inside the goal ball with the goal
        in sight of their start (their point becomes the goal, the rest of the way counts)."""
        d = np.linalg.norm(p - goal, axis=1)
        near = ~done & (d <= step_m)
        ball = ~done & ~near & (d <= reach)
        if clear is not None:
            for q in np.flatnonzero(ball):
                ball[q] = bool(clear(start[q : q + 1], goal[None])[0])
        p[ball] = goal
        length[ball] += d[ball]
        return done | near | ball

    done = at_goal(p, length, np.zeros(p.shape[0], dtype=bool))
    best_p, best_len, sighted = p.copy(), length.copy(), np.ones(p.shape[0], dtype=bool)
    for k in range(max(1, round(lookahead_m / step_m))):
        a, ok = _heun_directions(fld, p, step_m)
        move = ~done & ok
        d = np.where(move[:, None], a * step_m, 0.0)
        p = fld.grid.clamp(p + d)
        length += np.where(move, step_m, 0.0)
        done = at_goal(p, length, done)
        if clear is not None:
            ok = sighted & (np.asarray(clear(start, p), dtype=bool) | (k == 0))
            best_p[ok], best_len[ok], sighted = p[ok], length[ok], ok
    if clear is not None:
        p, length = best_p, best_len
    at_goal_now = np.linalg.norm(p - goal, axis=1) <= step_m
    p[at_goal_now] = goal
    t_end = np.where(at_goal_now, 0.0, fld.query(p)[0])
    saved = t_start - t_end
    lo, hi = speed_bounds_mps
    s = np.where(saved > 1e-6, np.linalg.norm(p - start, axis=1) / np.maximum(saved, 1e-6), hi)
    s = np.where(at_goal_now & (length == 0.0), lo, s)
    return p, t_end, np.clip(s, lo, hi)


def _random_scene(seed: int, solver: str = "fmm") -> tuple[TimeToGoField, np.ndarray, np.random.Generator]:
    """Random blocks, a speed varying in space (so ``T`` has no symmetry), a random goal."""
    rng = np.random.default_rng(seed)
    heights = np.zeros((200, 200))
    for _ in range(rng.integers(3, 9)):
        x0, y0 = rng.integers(10, 170, size=2)
        w, d = rng.integers(8, 30, size=2)
        heights[x0 : x0 + w, y0 : y0 + d] = rng.uniform(15.0, 80.0)
    a, b = rng.uniform(0.01, 0.05, size=2)

    def speed(p: np.ndarray) -> np.ndarray:
        return 8.0 + 6.0 * np.sin(a * p[..., 0]) * np.cos(b * p[..., 1]) + 0.05 * p[..., 2]

    belief = FunctionBelief(1.0, heights, speed, lambda p: np.zeros(p.shape[:-1]))
    grid = FieldGrid.for_area(200.0, 200.0, 10.0, 50.0, xy_step_m=4.0, z_step_m=10.0)
    infl = inflated_heights_m(heights, 1.0, MARGIN_M)
    while True:
        goal = np.array([*rng.uniform(5.0, 195.0, size=2), rng.uniform(10.0, 50.0)])
        if goal[2] >= infl[int(goal[0]), int(goal[1])]:
            break
    return compute_time_to_go(belief, goal, grid, MARGIN_M, 15.0, solver=solver), infl, rng


@pytest.mark.parametrize("seed", range(12))
def test_compiled_carrots_equal_the_vectorised_formula(seed: int) -> None:
    fld, infl, rng = _random_scene(seed)
    # Points anywhere (inside walls, outside the grid, next to the goal) and the goal itself.
    pts = np.column_stack(
        [rng.uniform(-10.0, 210.0, 40), rng.uniform(-10.0, 210.0, 40), rng.uniform(5, 60, 40)]
    )
    pts[:3] = fld.goal_m + rng.normal(scale=1.5, size=(3, 3))
    for lookahead, step in ((30.0, 2.0), (12.0, 4.0), (1.0, 2.0)):
        for sight in (False, True):

            def clear(a: np.ndarray, b: np.ndarray) -> np.ndarray:
                return segments_clear(a, b, infl, 1.0)

            want = _reference_carrots(fld, pts, lookahead, step, (0.5, 15.0), clear if sight else None)
            got = fld.carrots(pts, lookahead, step, (0.5, 15.0), (infl, 1.0) if sight else None)
            for w, g in zip(want, got, strict=True):
                assert w.shape == g.shape
                assert np.array_equal(w, g), np.abs(w - g).max()


@pytest.mark.parametrize("seed", range(12))
def test_compiled_descent_equals_the_python_loop(seed: int) -> None:
    fld, _, rng = _random_scene(seed)
    for _ in range(20):
        p = np.array([*rng.uniform(-10.0, 210.0, size=2), rng.uniform(5.0, 60.0)])
        n_steps = int(rng.integers(1, 200))
        got = fld.descent_path(p, 4.0 * n_steps, 4.0)
        want = descent_path_py(fld.time_s, fld.grid, fld.goal_m, p, n_steps, 4.0)
        assert np.array_equal(got, want)
    # A descent from far away reaches the goal ball and stops there.
    path = fld.descent_path(np.array([2.0, 2.0, 30.0]), 2000.0, 2.0)
    assert np.linalg.norm(path[-1] - fld.goal_m) <= 2.0 + 1e-9 or len(path) == 1001


def _query_numpy(fld: TimeToGoField, xyz_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The vectorised numpy query ``TimeToGoField.query`` used before its compiled kernel."""
    g = fld.grid
    p = g.clamp(xyz_m)
    idx, frac = [], []
    with np.errstate(invalid="ignore"):
        for k, ax in enumerate((g.x_m, g.y_m, g.z_m)):
            step = ax[1] - ax[0]
            u = (p[..., k] - ax[0]) / step
            i = np.clip(np.floor(u).astype(np.intp), 0, ax.size - 2)
            idx.append(i)
            frac.append(u - i)
    (i, j, l), (fx, fy, fz) = idx, frac
    T = fld.time_s
    c = [T[i + di, j + dj, l + dl] for di in (0, 1) for dj in (0, 1) for dl in (0, 1)]
    z00, z01 = c[0] + fz * (c[1] - c[0]), c[2] + fz * (c[3] - c[2])
    z10, z11 = c[4] + fz * (c[5] - c[4]), c[6] + fz * (c[7] - c[6])
    y0, y1 = z00 + fy * (z01 - z00), z10 + fy * (z11 - z10)
    val = y0 + fx * (y1 - y0)
    sx, sy, sz = (g.x_m[1] - g.x_m[0], g.y_m[1] - g.y_m[0], g.z_m[1] - g.z_m[0])
    gx = (y1 - y0) / sx
    gy = ((1 - fx) * (z01 - z00) + fx * (z11 - z10)) / sy
    dz = [c[2 * q + 1] - c[2 * q] for q in range(4)]
    gz = ((1 - fx) * ((1 - fy) * dz[0] + fy * dz[1]) + fx * ((1 - fy) * dz[2] + fy * dz[3])) / sz
    return np.asarray(val), np.stack([gx, gy, gz], axis=-1)


@pytest.mark.parametrize("seed", range(4))
def test_query_equals_the_vectorised_formula(seed: int) -> None:
    """The compiled query gives the vectorised formula's value and gradient bit for bit: inside
    the grid, on cell centres, beyond every edge (clamped), at NaN and infinite coordinates,
    for shapes (3,), (n, 3) and (a, b, 3)."""
    rng = np.random.default_rng(seed)
    heights = np.zeros((200, 200))
    heights[60:140, 90:110] = rng.uniform(20.0, 80.0)
    grid = FieldGrid.for_area(200.0, 200.0, 10.0, 50.0)
    belief = FunctionBelief(
        1.0, heights, lambda p: np.full(p.shape[:-1], 8.0), lambda p: np.zeros(p.shape[:-1])
    )
    fld = compute_time_to_go(belief, np.array([180.0, 30.0, 30.0]), grid, 2.0, 10.0)
    pts = rng.uniform([-30.0, -30.0, 0.0], [230.0, 230.0, 70.0], size=(500, 3))
    pts[:60] = np.stack(
        [rng.choice(grid.x_m, 60), rng.choice(grid.y_m, 60), rng.choice(grid.z_m, 60)], axis=1
    )
    pts[60:66] = [[np.nan, 50, 30], [50, np.nan, 30], [50, 50, np.nan], [np.inf, 50, 30], [50, -np.inf, 30],
                  [np.nan, np.nan, np.nan]]  # fmt: skip
    for shaped in (pts, pts.reshape(10, 50, 3), pts[7]):
        v, g = fld.query(shaped)
        v0, g0 = _query_numpy(fld, shaped)
        assert v.shape == np.shape(v0) and g.shape == g0.shape
        np.testing.assert_array_equal(v, v0)
        np.testing.assert_array_equal(g, g0)
