"""The windowed time-to-go field: routes against the whole-area field's on random cities, the
window that covers the area, a destination beyond the window, the coarse field's obstacles."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ecaaf.config import Scenario
from ecaaf.planning.field import FieldGrid, compute_time_to_go
from ecaaf.planning.field.window import (
    coarse_grid,
    coarse_heights_m,
    compute_coarse_time_to_go,
    compute_windowed_time_to_go,
    place_window,
)
from ecaaf.planning.raster import inflated_heights_m
from ecaaf.world.city import generate_manhattan

from .._scenes import const_belief

MARGIN_M = 3.0
SPEED_MPS = 10.0
FACTOR = 4  # coarse cells of 4 x 4 field cells: 16 m (the default)
SOLVE = {"margin_m": MARGIN_M, "max_speed_mps": 15.0, "vertical_extra_m": 2.5}
#: A route has arrived once it enters the goal ball (0.75 x the 10 m layer step), where ``T``
#: is the exact cone ``|p - g| / v`` and the rest is flown straight: the descents of both fields
#: dither a few metres from the goal at the grid's resolution, which is no part of the route.
GOAL_BALL_M = 7.5


def _grid(size_m: float) -> FieldGrid:
    return FieldGrid.for_area(size_m, size_m, 10.0, 50.0, xy_step_m=4.0, z_step_m=10.0)


def _route_length_m(path: np.ndarray, goal: np.ndarray) -> tuple[float, bool]:
    """Length of a path up to its first point in the goal ball, then straight to the goal; and
    whether it got there."""
    d = np.linalg.norm(path - goal, axis=1)
    near = np.flatnonzero(d <= GOAL_BALL_M)
    end = int(near[0]) + 1 if near.size else len(path)
    length = float(np.linalg.norm(np.diff(path[:end], axis=0), axis=1).sum())
    return length + (float(d[end - 1]) if near.size else 0.0), bool(near.size)


def _receding_route(bel, start, goal, grid, infl, coarse, window_m: float, advance_m: float) -> np.ndarray:
    """The route the windowed field yields: solve it on the window round the UAV, follow
    ``-grad T`` for ``advance_m``, solve again there, ... (the planner's loop, less the MPC)."""
    path = [np.asarray(start, dtype=float)]
    p = path[0]
    for _ in range(200):
        if np.linalg.norm(p - goal) <= GOAL_BALL_M:
            break
        win = place_window(grid, p, window_m, FACTOR)
        fld = compute_windowed_time_to_go(bel, goal, grid, win, infl, coarse, **SOLVE)
        seg = fld.descent_path(p, advance_m, 1.0)
        if len(seg) == 1:
            break
        path.extend(seg[1:])
        p = seg[-1]
    return np.array(path)


def _city(size_m: float, seed: int) -> tuple[np.ndarray, float, np.ndarray, np.ndarray]:
    """A random Manhattan city (the case study's generator), its block period, and a start and
    destination in its streets at least 0.6 x the area's side apart."""
    sc = Scenario.model_validate({"seed": seed, "area": {"size_x_m": size_m, "size_y_m": size_m}})
    city = generate_manhattan(sc)
    period = sc.city.building_width_m + sc.city.street_width_m
    infl = inflated_heights_m(city.heights_m, 1.0, MARGIN_M)
    rng = np.random.default_rng(seed)
    free = np.argwhere(infl == 0.0) + 0.5
    start = goal = np.zeros(3)
    while np.linalg.norm(start - goal) < 0.6 * size_m:
        a, b = free[rng.choice(len(free), 2, replace=False)]
        start, goal = np.array([a[0], a[1], rng.uniform(15, 45)]), np.array([b[0], b[1], rng.uniform(15, 45)])
    return city.heights_m, period, start, goal


@pytest.mark.parametrize(
    ("size_m", "seed"), [(300.0, 0), (300.0, 1), (300.0, 18), (400.0, 2), (480.0, 3), (600.0, 4), (600.0, 5)]
)
def test_windowed_route_is_within_the_stated_factor_of_the_whole_area_route(size_m: float, seed: int) -> None:
    """On random cities (the case study's generator, 300-600 m, random endpoints in the streets):
    the route the windowed field yields (160 m window, 16 m coarse cells, re-solved every 40 m)
    reaches the goal, never enters a known building, and is at most ``1 + c / P`` times the
    whole-area field's route, and its time-to-go at the start within that factor of the
    whole-area one's (``c`` = the coarse cell, ``P`` = the city's block period).

    The factor. The coarse field keeps a cell open where any fine cell under it is open: each
    building loses up to one coarse cell of its rim, so a route round it may look shorter by up
    to about one coarse cell per block it passes, a relative error of at most ``c / P`` (16 m
    over 57.7 m); the fine window repairs the route where it sees the building, so the route
    flown is off by no more than that either. The coarse field's own discretisation error
    (second order, ~1 % beyond 120 m at 4 m cells) is far below it.
    """
    heights, period, start, goal = _city(size_m, seed)
    grid = _grid(size_m)
    infl = inflated_heights_m(heights, 1.0, MARGIN_M)
    bel = const_belief(heights, SPEED_MPS)
    whole = compute_time_to_go(bel, goal, grid, inflated_m=infl, **SOLVE)
    coarse = compute_coarse_time_to_go(bel, goal, grid, coarse_grid(grid, FACTOR), infl, **SOLVE)
    route = _receding_route(bel, start, goal, grid, infl, coarse, 160.0, 40.0)
    whole_route = whole.descent_path(start, 5 * size_m, 1.0)
    bound = 1.0 + FACTOR * grid.xy_step_m / period

    length, arrived = _route_length_m(route, goal)
    whole_length, whole_arrived = _route_length_m(whole_route, goal)
    assert arrived and whole_arrived
    assert length <= bound * whole_length, (length, whole_length, bound)
    # Never into a known building (the raster, cell by cell at 1 m steps). Its safety margin is
    # the MPC's and the gate's: the descent of either field cuts the margin at corners (the
    # trilinear interpolant between a free and a blocked field cell).
    i, j = np.floor(route[:, 0]).astype(int), np.floor(route[:, 1]).astype(int)
    inside = heights[np.clip(i, 0, heights.shape[0] - 1), np.clip(j, 0, heights.shape[1] - 1)] >= route[:, 2]
    assert not inside.any(), route[inside][:3]
    win = place_window(grid, start, 160.0, FACTOR)
    assert not win.covers(grid)
    t_win = float(compute_windowed_time_to_go(bel, goal, grid, win, infl, coarse, **SOLVE).query(start)[0])
    t_whole = float(whole.query(start)[0])
    assert t_whole / bound <= t_win <= bound * t_whole, (t_win, t_whole)


def test_a_window_that_covers_the_area_is_the_whole_area_field_bit_for_bit() -> None:
    heights, _, start, goal = _city(300.0, 1)
    grid = _grid(300.0)
    infl = inflated_heights_m(heights, 1.0, MARGIN_M)
    bel = const_belief(heights, SPEED_MPS)
    whole = compute_time_to_go(bel, goal, grid, inflated_m=infl, **SOLVE)
    for window_m in (300.0, 1e5):
        win = place_window(grid, start, window_m, FACTOR)
        assert win.covers(grid)
        fld = compute_windowed_time_to_go(bel, goal, grid, win, infl, None, **SOLVE)
        assert np.array_equal(fld.time_s, whole.time_s) and np.array_equal(fld.reached, whole.reached)
    # Nor does a window one cell short of the area cover it.
    assert not place_window(grid, start, 296.0, FACTOR).covers(grid)


def test_a_destination_beyond_the_window_gives_finite_values_falling_towards_it() -> None:
    """Empty 400 m area, goal 300 m east of the UAV, 160 m window: every edge cell is a source
    with a finite time; T inside the window falls towards the goal's side, its gradient points
    at the goal, and T at the UAV is the distance over the speed within the coarse field's
    stated error (2 % at 4 m cells beyond 120 m; four times the cell, four times the error)."""
    size = 400.0
    grid = _grid(size)
    bel = const_belief(np.zeros((400, 400)), SPEED_MPS)
    infl = np.zeros((400, 400))
    goal, uav = np.array([380.0, 200.0, 30.0]), np.array([80.0, 200.0, 30.0])
    coarse = compute_coarse_time_to_go(bel, goal, grid, coarse_grid(grid, FACTOR), infl, **SOLVE)
    win = place_window(grid, uav, 160.0, FACTOR)
    fld = compute_windowed_time_to_go(bel, goal, grid, win, infl, coarse, **SOLVE)
    g = fld.grid
    assert g.x_m[-1] < goal[0] - 100.0  # the goal lies well beyond the window
    assert fld.reached.all() and np.isfinite(fld.time_s).all()
    assert fld.time_s.max() < fld.unreachable_time_s
    east, west = fld.time_s[-1], fld.time_s[0]  # the edges facing and opposite the goal
    assert np.all(east < west)
    row = fld.time_s[:, np.argmin(np.abs(g.y_m - uav[1])), np.argmin(np.abs(g.z_m - uav[2]))]
    assert np.all(np.diff(row) < 0)  # falls cell by cell towards the goal
    value, grad = fld.query(uav)
    to_goal = (goal - uav) / np.linalg.norm(goal - uav)
    assert -np.dot(grad, to_goal) / np.linalg.norm(grad) > 0.98
    dist = float(np.linalg.norm(goal - uav))
    assert abs(float(value) * SPEED_MPS - dist) <= 4 * 0.02 * dist


def test_the_coarse_field_blocks_a_cell_only_when_every_fine_cell_under_it_is_blocked() -> None:
    """Brute force: a coarse cell is blocked in a layer iff all its fine field cells are; hence
    every free fine cell lies in a free coarse cell, and the coarse field reaches every cell the
    whole-area field reaches (checked on a random block scene)."""
    rng = np.random.default_rng(7)
    heights = np.zeros((150, 150))
    for _ in range(60):
        x, y = rng.integers(0, 140, size=2)
        w, d = rng.integers(3, 30, size=2)
        heights[x : x + w, y : y + d] = rng.uniform(5.0, 60.0)
    heights[70:80, 70:80] = 0.0
    grid = _grid(150.0)
    cg = coarse_grid(grid, FACTOR)
    infl = inflated_heights_m(heights, 1.0, MARGIN_M)
    bel = const_belief(heights, SPEED_MPS)
    goal = np.array([75.0, 75.0, 30.0])
    whole = compute_time_to_go(bel, goal, grid, inflated_m=infl, **SOLVE)
    coarse = compute_coarse_time_to_go(bel, goal, grid, cg, infl, **SOLVE)
    tops = coarse_heights_m(infl, 1.0, grid, cg)
    assert tops.shape == (math.ceil(grid.x_m.size / FACTOR),) * 2
    nx = grid.x_m.size
    for a in range(cg.x_m.size):
        for b in range(cg.y_m.size):
            fine = whole.blocked[
                a * FACTOR : min((a + 1) * FACTOR, nx), b * FACTOR : min((b + 1) * FACTOR, nx)
            ]
            assert np.array_equal(coarse.blocked[a, b], fine.all(axis=(0, 1))), (a, b)
    # (Cells in the fine goal ball are open whatever the obstacles: not a question of them.)
    outside_ball = np.linalg.norm(grid.centres_m() - goal, axis=-1) > whole.goal_radius_m
    i, j, l = np.nonzero(whole.reached & outside_ball)
    assert coarse.reached[i // FACTOR, j // FACTOR, l].all()


def test_window_config_is_validated_with_one_line_naming_the_field() -> None:
    from ecaaf.config import scenario_from_dict
    from ecaaf.errors import ConfigError

    big = {"area": {"size_x_m": 1000.0, "size_y_m": 1000.0}}
    with pytest.raises(
        ConfigError,
        match=r"planning\.field\.window_m \(280\.0\) must be at least 2 x uav\.max_speed_mps x planning\.horizon_s = 300 m",
    ):
        scenario_from_dict({**big, "planning": {"field": {"window_m": 280.0}}})
    with pytest.raises(ConfigError, match=r"planning\.field_solver = 'fmm'"):
        scenario_from_dict({**big, "planning": {"field_solver": "skfmm"}})
    with pytest.raises(ConfigError, match=r"planning\.field\.window_m"):
        scenario_from_dict({"planning": {"field": {"window_m": 0.0}}})
    # Slower UAV, shorter reach; and a window as large as the area is the whole-area field,
    # whatever the reach.
    scenario_from_dict({**big, "uav": {"max_speed_mps": 10.0}, "planning": {"field": {"window_m": 200.0}}})
    scenario_from_dict({"planning": {"horizon_s": 20.0, "field_solver": "skfmm"}})


def test_the_planner_flies_a_windowed_field_safely() -> None:
    """Closed loop on a 600 m city with a 320 m window: every plan safe, the fields window-sized
    with the coarse field pricing their edge, progress towards a goal beyond the window."""
    from ecaaf.config import scenario_from_dict
    from ecaaf.planning.planner import OnlinePlanner
    from ecaaf.world.stations import street_intersections

    from .._scenes import assert_plan_safe, fly

    sc = scenario_from_dict(
        {
            "seed": 3,
            "area": {"size_x_m": 600.0, "size_y_m": 600.0},
            "planning": {"field": {"window_m": 320.0}},
        }
    )
    city = generate_manhattan(sc)
    crossings = street_intersections(city)
    a = crossings[np.argmin(np.linalg.norm(crossings - 100.0, axis=1))]
    b = crossings[np.argmin(np.linalg.norm(crossings - 500.0, axis=1))]
    start, goal = np.array([a[0], a[1], 30.0]), np.array([b[0], b[1], 30.0])
    planner = OnlinePlanner(sc.planning, sc.uav, city.size_m, goal)
    bel = const_belief(city.heights_m, SPEED_MPS)
    shapes = []

    def check(plan) -> None:
        assert plan.safe, plan.reason
        assert_plan_safe(plan, city.boxes, sc.planning.safety_margin_m, sc.uav, city.size_m)
        shapes.append(planner.field.grid.shape)

    path, plans = fly(planner, bel, start, steps=14, on_plan=check)
    assert set(shapes) == {(80, 80, 5)}
    assert planner.fields.coarse_recomputes >= 1
    assert sum(p.source == "mpc" for p in plans) >= 0.8 * len(plans)
    assert plans[-1].time_to_go_s < plans[0].time_to_go_s
    assert np.linalg.norm(path[-1] - goal) < np.linalg.norm(start - goal) - 30.0
