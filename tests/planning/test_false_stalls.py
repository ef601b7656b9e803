"""The mechanisms of missions that ended "unreachable" (now ``stalled``) with a reachable goal,
and of one that flew out of the area, each rebuilt by hand at the level where it lived.

The notes name the campaign missions; ``tests/sim/test_campaign_stalls.py`` replays them whole.
"""

from __future__ import annotations

import numpy as np
import pytest

from ecaaf.planning.belief import FunctionBelief
from ecaaf.planning.field import FieldGrid, TimeToGoField, compute_time_to_go
from ecaaf.planning.field.fill import raise_pits
from ecaaf.planning.raster import inflated_heights_m
from ecaaf.planning.trajectory import axes_leaving_area, braking_accels, simulate
from ecaaf.planning.warmstart import stage_data

from ._scenes import replan_context, small_planner


def _goal_column_belief(goal_m: np.ndarray) -> FunctionBelief:
    """LoS only in the top metres under the 50 m ceiling, NLoS below (onboard SLAM's 3 m/s up
    to 42 m, 7 m/s up to 47 m, 9.9 m/s above), one building 7 m from the goal: the situation
    round the destination of campaign seed 7, test 47 (GlobeMap)."""
    heights = np.zeros((120, 120))
    heights[int(goal_m[0]) - 40 : int(goal_m[0]) - 7, :] = 45.0  # a block 7 m west of the goal

    def speed(p: np.ndarray) -> np.ndarray:
        z = p[..., 2]
        return np.where(z < 42.0, 3.0, np.where(z < 47.0, 7.0, 9.9))

    def nlos(p: np.ndarray) -> np.ndarray:
        return (p[..., 2] < 47.0).astype(float)

    return FunctionBelief(1.0, heights, speed, nlos)


def test_carrot_of_a_walk_into_the_goal_ball_is_the_goal() -> None:
    """Campaign seed 7, test 47 (GlobeMap): the UAV came over its destination at the 50 m ceiling
    (the only LoS layer), 0.5 m from it horizontally and 20 m above, and hovered there for 60 s.
    The MPC's cone models of T walked -grad T in 2 m steps from each stage; above the goal the
    trilinear T of the 10 m layers is a valley whose steepest descent zigzags across the goal's
    column, so the 30 m walk ended 4 m above the goal at T = 1.8 s, never within a step of it,
    and its speed (walked length / time saved) made the cone say 3.4 s where T is 4.7 s: the
    cones promised too little for descending through 17 m of NLoS. Now a walk that enters the
    goal ball (where T is the exact cone to the goal) with the goal in sight ends at the goal,
    and the cone is the secant of T: exact at the point and at its apex."""
    goal = np.array([60.0, 60.0, 30.0])
    belief = _goal_column_belief(goal)
    grid = FieldGrid.for_area(120.0, 120.0, 10.0, 50.0)
    fld = compute_time_to_go(belief, goal, grid, 3.0, 15.0, nlos_weight=1.0)
    start = goal + np.array([[0.5, -0.3, 19.96]])
    infl = np.zeros((120, 120))
    apex, t_apex, s = fld.carrots(start, 30.0, 2.0, (0.25, 15.0), (infl, 1.0))
    np.testing.assert_array_equal(apex[0], goal)
    assert t_apex[0] == 0.0
    # The cone is the secant of T: exact at the point (T there) and at the apex (0).
    t0 = float(fld.query(start)[0][0])
    assert s[0] == pytest.approx(float(np.linalg.norm(goal - start[0])) / t0, rel=1e-12)
    # A roof over the goal with a shaft narrower than the margins (inflated, closed): the goal
    # is not in sight, so the walk keeps its farthest point in sight, above the roof.
    roof = np.zeros((120, 120))
    roof[55:66, 55:66] = 34.0
    roof[58:63, 58:63] = 0.0
    infl = inflated_heights_m(roof, 1.0, 3.0)
    apex2, t2, _ = fld.carrots(start, 30.0, 2.0, (0.25, 15.0), (infl, 1.0))
    assert apex2[0, 2] > 37.0 and t2[0] > 0.0


def test_wall_with_lower_time_to_go_behind_it_is_no_shortcut() -> None:
    """Campaign seed 3, test 6 (Baseline; and seed 0, test 9 with the nadir antenna): the UAV
    started in a street next to a block whose face it mapped at once (its top unseen: a wall
    to the 150 m prior), the street beside the face blocked up to the UAV's layer by columns
    only crossed above (the cautious raster); behind the face the block was unknown, hence
    free, and its time-to-go lower (the straight way to the goal). Blocked cells took the time
    of their nearest reached cell plus the distance at the fill speed; for the face's cells at
    the UAV's layer that cell lay behind the face: the wall sat below the street, -grad T at
    the UAV pointed into it, the MPC's cones pulled the plan against it and the UAV hovered
    there for 60 s. Now no blocked cell lies below a reached cell next to it, and the descent
    next to the face climbs over the street's low part and goes round the face's end."""
    heights = np.zeros((200, 120))
    heights[100:101, 0:100] = 150.0  # the mapped face, open north of y = 100
    heights[104:108, 0:100] = 30.0  # the street beside it, crossed above only up to 30 m
    belief = FunctionBelief(
        1.0, heights, lambda p: np.full(p.shape[:-1], 10.0), lambda p: np.zeros(p.shape[:-1])
    )
    goal = np.array([20.0, 50.0, 30.0])
    fld = compute_time_to_go(belief, goal, FieldGrid.for_area(200.0, 120.0, 10.0, 50.0), 3.0, 15.0)
    T, reached, blocked = fld.time_s, fld.reached, fld.blocked
    # Every blocked cell is at least as high as each reached cell next to it (26-neighbourhood).
    for i, j, k in np.argwhere(blocked & ~reached):
        box = (slice(max(i - 1, 0), i + 2), slice(max(j - 1, 0), j + 2), slice(max(k - 1, 0), k + 2))
        if reached[box].any():
            assert T[i, j, k] >= T[box][reached[box]].max(), (i, j, k)
    # Beside the face, 1.5 m from its margin, above the street's low part: the descent leads
    # up and away from the face, then round its end, never through it.
    for y in (20.0, 50.0, 80.0):
        p = np.array([104.5, y, 35.0])
        _, g = fld.query(p)
        assert -g[0] > 0.0, (y, g)
        # 160 m: the walk from y = 20 (100 m along the face, zigzagging over the street) crossed at
        # step 60 of 60 with the former fill, and at step 61 with walls rising from every cell.
        path = fld.descent_path(p, 160.0, 2.0)
        west = np.flatnonzero(path[:, 0] < 101.0)
        assert west.size and path[west[0], 1] > 100.0, path[::6]  # it crosses past the face's end


def test_a_stage_speed_limit_holds_at_its_neighbours_too() -> None:
    """Campaign seed 0, test 9 (GlobeMap, one BS element, BS-aimed antenna; test 6 with NLoS
    weight 5 alike): at rest before a 2 m band of low predicted speed (3 m/s: the serving link
    turns NLoS while an interferer is in LoS) between LoS (10.5 m/s) and NLoS (7.5 m/s). Each
    stage's limit was the belief's at its own warm-start point, so a plan one stage behind its
    warm start crossed the band under the next stage's higher limit; the next warm start (that
    plan shifted, capped at the band) fell behind again, the faces chosen from it pinned the
    horizon's end short of the corner ahead, and every plan waited one stage: the UAV flew none
    of them for 60 s. A stage's limit is now the lowest at its warm point and at the warm points
    one stage before and after (hand-computed below)."""

    def speed(p: np.ndarray) -> np.ndarray:
        y = p[..., 1]
        return np.where(y > 106.0, 10.5, np.where(y > 104.0, 3.0, 7.5))

    belief = FunctionBelief(1.0, np.zeros((200, 200)), speed, lambda p: np.zeros(p.shape[:-1]))
    planner = small_planner((200.0, 200.0), np.array([110.0, 20.0, 25.0]))
    p0 = np.array([110.0, 121.0, 25.0])
    planner.replan(belief, p0, np.zeros(3), 0.0)  # a field for the context
    N = planner.N
    # A warm start 2 m per stage southwards from p0: stage 8 alone (y = 105) lies in the band.
    y = 121.0 - 2.0 * np.arange(N + 1)
    warm_p = np.column_stack([np.full(N + 1, 110.0), y, np.full(N + 1, 25.0)])
    warm_v = np.tile([0.0, -4.0, 0.0], (N + 1, 1))
    ctx = replan_context(planner, belief, p0, np.zeros(3), 0.0, None)
    data = stage_data(ctx, warm_p, warm_v, planner.horizon, planner.planning, planner.problem.settings, 1.0)
    own = speed(warm_p)  # the belief's limit at p0 and at each stage's warm point
    assert own[8] == 3.0 and (own[[7, 9]] != 3.0).all()
    want = [min(own[max(k - 1, 0)], own[k], own[min(k + 1, N)]) for k in range(1, N + 1)]
    np.testing.assert_array_equal(data.speed_limit_mps, np.maximum(want, 1e-3))
    assert (data.speed_limit_mps[6:9] == 3.0).all() and data.speed_limit_mps[9] == 7.5


def test_braking_at_the_area_edge_stays_inside_the_area() -> None:
    """Campaign seed 0, test 9 with NLoS weight 0 (Baseline): a plan ran along the area's south
    edge (y = 0.08 m: the MPC's area bound has no margin) with a small outward velocity
    (-0.25 m/s) when the next solves failed; braking along -v (vertical first) drifted 0.2 m
    out of the area before it stopped and the mission crashed (``position outside the map``).
    Braking now takes the components heading out of the area first, with the vertical one."""
    planner = small_planner((400.0, 400.0), np.array([50.0, 200.0, 30.0]))
    belief = FunctionBelief(
        1.0, np.zeros((400, 400)), lambda p: np.full(p.shape[:-1], 10.0), lambda p: np.zeros(p.shape[:-1])
    )
    p0, v0 = np.array([302.9, 0.08, 13.2]), np.array([-8.3, -0.25, -1.3])
    planner.replan(belief, np.array([302.9, 5.0, 13.2]), np.zeros(3), 0.0)  # a field for the context
    a_max = planner.uav.max_accel_mps2
    plain = braking_accels(v0, planner.N, planner.dt, a_max)
    plain_p, _ = simulate(p0, v0, plain, planner.dt)
    assert axes_leaving_area(plain_p, (400.0, 400.0)) == (1,)  # along -v it leaves through y = 0
    ctx = replan_context(planner, belief, p0, v0, 0.5, None)
    plan = planner.gate.brake(ctx, "test", None)
    assert plan.safe, plan.reason
    assert plan.position_m[:, 1].min() >= 0.0
    assert np.linalg.norm(plan.velocity_mps[-1]) < 1e-9  # it stops
    assert np.linalg.norm(plan.accel_mps2, axis=1).max() <= a_max + 1e-9
    # (y, z) braked first stop within one stage (|v_yz| / dt = 2.65 m/s^2 < a_max): y moves
    # v_y dt / 2 = 0.0625 m, to 0.0175 m, and stays there.
    np.testing.assert_allclose(plan.position_m[1:, 1], 0.08 - 0.25 * planner.dt / 2, atol=1e-12)
    # The default (vertical first) is the former braking, value for value.
    z_first = braking_accels(v0, planner.N, planner.dt, a_max, first_axes=(2,))
    np.testing.assert_array_equal(z_first, plain)


def test_a_wall_rises_from_every_free_cell_next_to_it() -> None:
    """Campaign seed 1, test 19 (ECAAF): the UAV started at 30 m in a street slot 11 m wide
    between a 150 m wall (inflated from y = 350) and a block mapped up to 26 m, and hovered at
    (202.0, 348.2, 31.1) for 60 s after 10.9 m of flight. Its field cell (y 346-350, z 30-40;
    the x = 202 column below, T constant along x) had one reached corner, (346, 40) at 21.97 s;
    the blocked corner (350, 30) took the time of its nearest reached cell, two cells south
    under the block (21.39 s + 8 m at the 7.5 m/s fill speed = 22.46 s), which lay above its
    highest reached neighbour (21.97 s), so the pit rule left it there, below the blocked
    corners round it (23.30 s, 22.50 s): ``-grad T`` at the UAV pointed north into the wall,
    the descent and the MPC's cones zigzagged along its margin. Now every blocked cell rises
    from each reached neighbour at the fill speed (values hand-computed below, from the
    mission's field before the fill's raise), and the descent leaves the wall."""
    v = 7.5  # the fill speed: half the 15 m/s maximum
    ys, zs = np.array([342.0, 346.0, 350.0]), np.array([30.0, 40.0, 50.0])
    # (y, z) values of the x = 202 column; reached: T from the march, blocked: the nearest fill.
    col = np.array(
        [
            [21.39, 21.83, 22.37],  # y = 342: reached at every layer
            [21.39 + 4 / v, 21.97, 22.47],  # y = 346: blocked at z = 30 (the block's margin)
            [21.39 + 8 / v, 21.97 + 4 / v, 22.47 + 4 / v],  # y = 350: the wall's margin
        ]
    )
    reached = np.array([[1, 1, 1], [0, 1, 1], [0, 0, 0]], dtype=bool)
    T0 = np.repeat(col[None], 2, axis=0)  # two x columns (198, 202) alike
    reached3 = np.repeat(reached[None], 2, axis=0)
    blocked3 = ~reached3
    T = raise_pits(T0, reached3, blocked3, (4.0, 4.0, 10.0), v, 1000.0)

    def d(dy: float, dz: float) -> float:  # to the other column's neighbour (4 m off in x): the farthest
        return float(np.sqrt(16.0 + dy * dy + dz * dz))

    want = {
        (1, 0): max(21.39 + d(4, 0) / v, 21.83 + d(4, 10) / v, 21.97 + d(0, 10) / v),
        (2, 0): 21.97 + d(4, 10) / v,  # 23.50 s: it was left at 22.46 s
        (2, 1): max(21.97 + d(4, 0) / v, 22.47 + d(4, 10) / v),
        (2, 2): max(22.47 + d(4, 0) / v, 21.97 + d(4, 10) / v),
    }
    for (j, k), t in want.items():
        np.testing.assert_allclose(T[:, j, k], t, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(T[reached3], T0[reached3])  # reached cells keep their times
    grid = FieldGrid(np.array([198.0, 202.0]), ys, zs, 4.0, 10.0)
    fld = TimeToGoField(grid, np.array([137.5, 117.0, 30.0]), T, blocked3, reached3, 1000.0)
    _, g = fld.query(np.array([202.0, 348.23, 32.66]))  # where the UAV hovered
    assert -g[1] < 0.0 and -g[2] > 0.0, g  # away from the wall, up towards the reached corner
    # On the field before the raise's fix, the same point descended north into the wall.
    _, g_old = TimeToGoField(grid, fld.goal_m, _old_raise(T0, reached3), blocked3, reached3, 1000.0).query(
        np.array([202.0, 348.23, 32.66])
    )
    assert -g_old[1] > 0.0, g_old


def _old_raise(T0: np.ndarray, reached: np.ndarray) -> np.ndarray:
    """The former rule on the two-column scene above: a blocked cell rose only if it lay below
    its highest reached neighbour (of the four blocked ones, only (346, 30) did; hand-computed)."""
    T = T0.copy()
    T[:, 1, 0] = max(21.39 + np.sqrt(32.0) / 7.5, 21.83 + np.sqrt(132.0) / 7.5, 21.97 + np.sqrt(116.0) / 7.5)
    return T


def test_no_pit_inside_a_wall_behind_its_raised_face() -> None:
    """Campaign seed 0, test 1 (Baseline): the UAV came north up a 6 m corridor along the area's
    east edge (x 394..400; the margins leave x 397..400, which the 4 m field cells close) into
    the 17 m street at y 220..236 where its goal lies, and hovered 1.7 m short of the corner
    for 60 s. The corridor's cells are blocked: each took its nearest reached cell's time plus
    the distance at the fill speed. The row next to the street was raised to rise from the
    street's cells in every layer; the cell behind it, with no reached neighbour, kept street +
    8 m at the fill speed and lay below the raised row (2.85 s under 6.15 s): a pit where the
    descent, the cones and the plans ended. Here the same geometry on a 120 m area: the cells
    with no reached neighbour are now the shortest path from the raised ones through the wall,
    so no blocked cell lies below all its neighbours, and the descent from where the UAV hovered
    leaves the corridor into the street."""
    heights = np.zeros((120, 120))
    heights[:114, :60] = 54.0  # the block south of the street
    heights[:114, 77:] = 54.0  # the block north of it; the corridor x 114..120 along the east edge

    def speed(p: np.ndarray) -> np.ndarray:  # fast at the UAV's layer only (the street's others slower)
        return np.where(np.abs(p[..., 2] - 30.0) < 5.0, 15.0, 5.0)

    belief = FunctionBelief(1.0, heights, speed, lambda p: np.zeros(p.shape[:-1]))
    goal = np.array([114.9, 70.5, 30.0])  # in the street, 6.5 m from the corner's column
    fld = compute_time_to_go(belief, goal, FieldGrid.for_area(120.0, 120.0, 10.0, 50.0), 3.0, 15.0)
    T, reached, blocked = fld.time_s, fld.reached, fld.blocked
    x, ys, z = fld.grid.x_m, fld.grid.y_m, fld.grid.z_m
    ix, iz = x.size - 1, int(np.flatnonzero(z == 30.0)[0])
    assert (
        x[ix] == 118.0 and blocked[ix, ys < 62.0, iz].all() and reached[ix, (ys > 62) & (ys < 76), iz].all()
    )
    pits = [
        (i, j, k)
        for i, j, k in np.argwhere(blocked & ~reached)
        if T[max(i - 1, 0) : i + 2, max(j - 1, 0) : j + 2, max(k - 1, 0) : k + 2].min() >= T[i, j, k]
    ]
    assert pits == []  # the former fill left one at (118, 58, 30): 1.43 s under the raised 3.78 s
    # Up the corridor's column T falls all the way to the street.
    col = T[ix, (ys >= 10.0) & (ys <= 70.0), iz]
    assert (np.diff(col) < 0.0).all(), col
    # From where the UAV hovered (2 m short of the corner's node row) the walk leaves the wall.
    path = fld.descent_path(np.array([118.1, 57.9, 30.0]), 30.0, 2.0)
    assert path[:, 1].max() > 66.0, path


def test_cells_over_a_roof_lead_out_over_it_not_through_the_block() -> None:
    """Campaign seed 0, test 12 (ECAAF): the UAV flew at the 50 m ceiling over a 46 m roof
    (inflated 49 m: the gate lets it fly there) whose field cells the extra clearance over roofs
    closes (46 + 3 + 2.5 m), and hovered there for 60 s, 91.7 m from its goal. Those cells have
    no reached neighbour: the march inside walls gave them the shortest way out through the
    block below them, to its far face at a low, fast layer (21.0 s), under the street beside
    the roof at the ceiling (23.5 s), where the link was slow: -grad T pointed down into the
    roof, the cones and the plans with it. Here the same on a 160 m area, slow above 35 m: the
    cells the UAV may fly in now take their way out through such cells, the matter under them
    rises from them, and the descent from over the roof stays above it until it is past it."""
    heights = np.zeros((160, 120))
    heights[40:120, 30:90] = 46.0

    def speed(p: np.ndarray) -> np.ndarray:  # slow at the ceiling (ECAAF's link-limited speed there)
        return np.where(p[..., 2] < 35.0, 10.0, 2.0)

    belief = FunctionBelief(1.0, heights, speed, lambda p: np.zeros(p.shape[:-1]))
    goal = np.array([140.0, 60.0, 20.0])  # 17 m east of the block's inflated face, at 20 m
    grid = FieldGrid.for_area(160.0, 120.0, 10.0, 50.0)
    fld = compute_time_to_go(belief, goal, grid, 3.0, 15.0, vertical_extra_m=2.5)
    x, y = grid.x_m, grid.y_m
    over_roof = (x[:, None] > 44.0) & (x[:, None] < 116.0) & (y[None, :] > 34.0) & (y[None, :] < 86.0)
    assert fld.blocked[over_roof, -1].all() and not fld.reached[over_roof].any()
    # Over the roof, the matter under each ceiling cell lies above it (the former fill: 0.9 s below).
    assert (fld.time_s[over_roof, -2] > fld.time_s[over_roof, -1]).all()
    for start in ([80.0, 60.0, 49.96], [100.0, 40.0, 49.96], [60.0, 80.0, 49.96]):
        path = fld.descent_path(np.array(start), 150.0, 2.0)
        on_roof = (path[:, 0] > 37.0) & (path[:, 0] < 123.0) & (path[:, 1] > 27.0) & (path[:, 1] < 93.0)
        assert not on_roof[-1], path[::5]  # it leaves the roof ...
        assert (path[on_roof, 2] >= 49.0).all(), path[::5]  # ... above its inflated top (the former: 44.4 m)


def test_a_descent_follows_a_one_cell_corridor_instead_of_bouncing_across_it() -> None:
    """Campaign seed 2, test 50 (Baseline): after 22 m the UAV hovered for 60 s in a corridor
    the field's 4 m cells left one cell wide. Across it the trilinear T is a V whose gradient
    jumps at the floor: a walk of 1 m steps along ``-grad T`` crossed the floor at every step
    (y = 114.0, 113.2, 114.1, ...) and advanced 3 m in 30, so the MPC's cone apex stayed 3 m
    ahead and its plans ended where they began. A step now goes in the mean of the directions
    at its start and where a plain step would land: across the floor they cancel, along it
    they add, and the walk follows the floor."""
    grid = FieldGrid.for_area(200.0, 200.0, 10.0, 50.0)
    X, Y, Z = np.meshgrid(grid.x_m, grid.y_m, grid.z_m, indexing="ij")
    # Falls 0.35 s/m along the corridor (row y = 114 m), rises 2.2 s/m into the walls beside it
    # and 0.05 s/m with altitude (a floor across one axis; across two, the walk still bounces in
    # the second by a fraction of a step: 76 % of its length goes along with a 0.3 s/m V in z).
    T = 0.35 * (200.0 - X) + 2.2 * np.abs(Y - 114.0) + 0.05 * Z
    blocked = np.abs(Y - 114.0) > 1.0
    fld = TimeToGoField(grid, np.array([198.0, 114.0, 30.0]), T, blocked, ~blocked, 1e4)
    for start in (
        np.array([59.1, 114.0, 30.3]),
        np.array([59.1, 113.4, 30.0]),
        np.array([60.0, 114.9, 28.0]),
    ):
        path = fld.descent_path(start, 30.0, 1.0)
        assert path[-1, 0] - start[0] >= 0.9 * 30.0, path[::5]
        assert np.all(np.abs(path[5:, 1] - 114.0) <= 1.0)  # on the floor, not bouncing off the walls
        apex, _, speed = fld.carrots(start[None], 30.0, 1.0, (0.5, 15.0))
        assert apex[0, 0] - start[0] >= 0.9 * 30.0
        assert speed[0] == pytest.approx(1 / 0.35, rel=0.1)  # the cone's speed: the corridor's

    # The mechanism: plain steps along -grad T bounce across the floor.
    p = np.array([59.1, 114.0, 30.3])
    for _ in range(30):
        _, g = fld.query(p)
        p = p - g / np.linalg.norm(g)
    assert p[0] - 59.1 < 0.5 * 30.0
