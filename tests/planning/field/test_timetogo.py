"""Time-to-go field: eikonal accuracy, detours, unreachable goals."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from ecaaf.planning.field import FieldGrid, compute_time_to_go
from ecaaf.planning.field.inputs import solid_layers

from .._scenes import const_belief

MARGIN_M = 3.0


def _grid(size: float = 200.0) -> FieldGrid:
    return FieldGrid.for_area(size, size, 10.0, 50.0, xy_step_m=4.0, z_step_m=10.0)


@pytest.mark.parametrize(
    ("solver", "max_m", "layer_rel", "far_rel"),
    # Measured: fmm 1.76 m, 1.5 %, 0.75 %; skfmm 4.1 m, 3.6 %, 0.9 % (its zero-contour seeding).
    [("fmm", 2.0, 0.02, 0.01), ("skfmm", 5.0, 0.04, 0.02)],
)
def test_empty_world_is_distance_over_speed(
    solver: str, max_m: float, layer_rel: float, far_rel: float
) -> None:
    speed = 7.0
    grid = _grid()
    goal = np.array([100.0, 100.0, 30.0])
    fld = compute_time_to_go(
        const_belief(np.zeros((200, 200)), speed), goal, grid, MARGIN_M, 15.0, solver=solver
    )
    centres = grid.centres_m()
    dist = np.linalg.norm(centres - goal, axis=-1)
    err_m = (fld.time_s - dist / speed) * speed  # error as path length
    # Stated discretisation error (second-order FMM, 4 m x 4 m x 10 m) as path length: anywhere
    # (worst for cells a layer or two off the goal's altitude), in the goal's layer beyond two
    # cells, beyond 120 m.
    assert np.abs(err_m).max() <= max_m, np.abs(err_m).max()
    layer = np.isclose(centres[..., 2], goal[2]) & (dist > 2 * grid.xy_step_m)
    assert np.max(np.abs(err_m[layer]) / dist[layer]) < layer_rel
    far = dist > 120.0
    assert np.max(np.abs(err_m[far]) / dist[far]) < far_rel
    assert fld.reached.all()
    # Gradient of the interpolant: magnitude 1/speed, pointing away from the goal.
    pts = np.array([[20.0, 30.0, 30.0], [180.0, 150.0, 20.0]])
    _, g = fld.query(pts)
    np.testing.assert_allclose(np.linalg.norm(g, axis=1), 1 / speed, rtol=0.05)
    away = (pts - goal) / np.linalg.norm(pts - goal, axis=1)[:, None]
    assert np.all(np.sum(away * g, axis=1) / np.linalg.norm(g, axis=1) > 0.98)


def test_speed_field_is_used() -> None:
    grid = _grid()
    goal = np.array([180.0, 100.0, 30.0])
    slow = compute_time_to_go(const_belief(np.zeros((200, 200)), 3.0), goal, grid, MARGIN_M, 15.0)
    fast = compute_time_to_go(const_belief(np.zeros((200, 200)), 12.0), goal, grid, MARGIN_M, 15.0)
    p = np.array([20.0, 100.0, 30.0])
    assert slow.query(p)[0] == pytest.approx(4 * fast.query(p)[0], rel=0.01)
    assert fast.query(p)[0] == pytest.approx(160.0 / 12.0, rel=0.02)


def test_routes_around_a_wall_with_the_detour_length() -> None:
    speed = 10.0
    heights = np.zeros((200, 200))
    heights[98:102, 0:150] = 100.0  # wall x in [98, 102), y in [0, 150), taller than any layer
    grid = _grid()
    goal = np.array([150.0, 50.0, 30.0])
    fld = compute_time_to_go(const_belief(heights, speed), goal, grid, MARGIN_M, 15.0)
    start = np.array([50.0, 50.0, 30.0])
    t_start = float(fld.query(start)[0])
    straight = np.linalg.norm(goal - start) / speed

    # Shortest path: around the inflated wall end (y = 150 + 3 m) at altitude 30 m; the
    # coarse (4 m) blocking is conservative and moves the corners out to the next coarse
    # boundary (x in [92, 108), y < 156).
    def detour(x0: float, x1: float, y: float) -> float:
        return float(np.hypot(x0 - start[0], y - start[1]) + (x1 - x0) + np.hypot(goal[0] - x1, y - goal[1]))

    assert t_start > 2.0 * straight
    assert detour(95.0, 105.0, 153.0) / speed <= t_start <= 1.04 * detour(92.0, 108.0, 156.0) / speed
    assert fld.blocked[24, 10, 2] and not fld.reached[24, 10, 2]
    # Cells of the wall carry finite, larger-than-neighbour times (smooth interpolant).
    assert np.isfinite(fld.time_s).all()


def test_enclosed_goal_is_unreachable() -> None:
    heights = np.zeros((200, 200))
    heights[80:120, 80:120] = 100.0
    heights[90:110, 90:110] = 0.0  # a courtyard, walls taller than the altitude limit
    fld = compute_time_to_go(
        const_belief(heights, 8.0), np.array([100.0, 100.0, 30.0]), _grid(), MARGIN_M, 15.0
    )
    assert not fld.is_reachable(np.array([20.0, 20.0, 30.0]))
    assert fld.is_reachable(np.array([100.0, 96.0, 30.0]))
    assert fld.query(np.array([20.0, 20.0, 30.0]))[0] >= fld.unreachable_time_s - 1e-9


def test_is_reachable_equals_the_dense_neighbourhood_test() -> None:
    """``is_reachable`` reads the box of rows, columns and layers near the point; it equals the
    dense mask over the whole grid, at random points, on the grid's edges and beyond them."""
    heights = np.zeros((200, 200))
    heights[80:120, 80:120] = 100.0
    heights[90:110, 90:110] = 0.0
    fld = compute_time_to_go(
        const_belief(heights, 8.0), np.array([100.0, 100.0, 30.0]), _grid(), MARGIN_M, 15.0
    )
    g = fld.grid
    rng = np.random.default_rng(3)
    pts = rng.uniform([-20.0, -20.0, 0.0], [220.0, 220.0, 70.0], size=(400, 3))
    pts[:40, :2] = rng.choice(g.x_m, size=(40, 2))  # exactly on cell centres: ties at the bounds
    seen = set()
    for p in pts:
        for cells in (0, 1, 3):
            near = (
                (np.abs(g.x_m - p[0]) <= cells * g.xy_step_m)[:, None, None]
                & (np.abs(g.y_m - p[1]) <= cells * g.xy_step_m)[None, :, None]
                & (np.abs(g.z_m - p[2]) <= g.z_step_m)[None, None, :]
            )
            want = bool(np.any(fld.reached & near))
            assert fld.is_reachable(p, cells) == want
            seen.add(want)
    assert seen == {True, False}


def test_low_building_is_overflown() -> None:
    heights = np.zeros((200, 200))
    heights[90:110, :] = 25.0  # a long low block: fly over it at 30 m or more
    fld = compute_time_to_go(
        const_belief(heights, 10.0), np.array([150.0, 100.0, 40.0]), _grid(), MARGIN_M, 15.0
    )
    t = float(fld.query(np.array([50.0, 100.0, 40.0]))[0])
    assert fld.is_reachable(np.array([50.0, 100.0, 40.0]))
    assert t == pytest.approx(10.0, rel=0.03)
    assert fld.blocked[25, 25, :2].all() and not fld.blocked[25, 25, 3]


def test_carrots_stay_in_sight_round_a_corner() -> None:
    """An L-shaped route round a wall corner: the plain 30 m carrot lies round the corner (its
    segment from the start crosses the wall); the sighted carrot is the farthest descent point
    still in sight, and the cone's speed is consistent with the path to it."""
    from ecaaf.planning.raster import inflated_heights_m, segments_clear

    heights = np.zeros((200, 200))
    heights[60:140, 100:104] = 100.0  # a wall across y = 100..104 from x = 60 to 140
    belief = const_belief(heights, 10.0)
    goal = np.array([100.0, 180.0, 30.0])
    fld = compute_time_to_go(belief, goal, _grid(), MARGIN_M, 15.0)
    infl = inflated_heights_m(heights, 1.0, MARGIN_M)
    start = np.array([[132.0, 92.0, 30.0]])  # 8 m in front of the wall near its end, goal behind

    def clear(a, b):
        return segments_clear(a, b, infl, 1.0)

    plain = fld.carrots(start, 30.0, 2.0, (0.5, 15.0))
    sighted = fld.carrots(start, 30.0, 2.0, (0.5, 15.0), (infl, 1.0))
    assert not clear(start, plain[0])[0]  # the apex of the plain cone is behind the wall
    assert clear(start, sighted[0])[0]
    # Farther along the route than the start, and no farther than the plain carrot.
    t0 = fld.query(start)[0][0]
    assert plain[1][0] < sighted[1][0] < t0 - 1.0
    assert 0.5 <= sighted[2][0] <= 15.0


def test_nlos_weight_charges_predicted_nlos_time_along_the_route() -> None:
    """With weight w the field is the cost-to-go of time + w x NLoS time (the MPC's objective).

    Hand-computed: speed 8 m/s everywhere, NLoS (n = 1) in the slab 80 <= x < 120 at every
    altitude, goal (180, 100, 30), point (20, 100, 30): 160 m at 8 m/s = 20 s, of which 40 m
    (5 s) in NLoS, so T = 20 + w 5 s; the slab's NLoS can't be avoided, so the route is the
    same and only the charge grows. The stored speed stays the flight speed (the warm start's
    speed limit), not the slowed march speed."""
    from ecaaf.planning.belief import FunctionBelief

    grid = _grid()
    goal = np.array([180.0, 100.0, 30.0])
    nlos = lambda p: ((p[..., 0] >= 80.0) & (p[..., 0] < 120.0)).astype(float)  # noqa: E731
    belief = FunctionBelief(1.0, np.zeros((200, 200)), lambda p: np.full(p.shape[:-1], 8.0), nlos)
    p = np.array([20.0, 100.0, 30.0])
    for w in (0.0, 1.0, 3.0):
        fld = compute_time_to_go(belief, goal, grid, MARGIN_M, 15.0, nlos_weight=w)
        # the slab's edges lie on the 4 m grid's cell faces (centres at 2 + 4 i): exact to 2 %
        assert fld.query(p)[0] == pytest.approx(20.0 + 5.0 * w, rel=0.02), w
        assert fld.speed_mps is not None and np.all(fld.speed_mps == 8.0)
        assert (fld.nlos_prob is None) == (w == 0.0)
    # Reusing the stored speed and NLoS arrays gives the same field bit for bit.
    fld = compute_time_to_go(belief, goal, grid, MARGIN_M, 15.0, nlos_weight=3.0)
    again = compute_time_to_go(
        belief, goal, grid, MARGIN_M, 15.0, speed_mps=fld.speed_mps, nlos_weight=3.0, nlos_prob=fld.nlos_prob
    )
    assert np.array_equal(fld.time_s, again.time_s)


def test_nlos_weight_prefers_a_los_detour_only_when_it_pays() -> None:
    """NLoS in the band 84 <= y < 116 for 60 <= x < 140 at all altitudes, speed 8 m/s. From
    (20, 96, 30) the straight 160 m (20 s) crosses 80 m of NLoS (10 s): T = 20 + 10 w. The
    detour round the band's near side (via (60, 82) and (140, 82)) is 41.8 + 80 + 43.9 = 165.7 m
    (20.7 s, no NLoS). Time-only (w = 0): the field crosses the band; w = 1: it goes round,
    T ~ 20.7 s (not 30 s)."""
    from ecaaf.planning.belief import FunctionBelief

    grid = _grid()
    goal = np.array([180.0, 100.0, 30.0])

    def nlos(q: np.ndarray) -> np.ndarray:
        box = (q[..., 0] >= 60.0) & (q[..., 0] < 140.0) & (q[..., 1] >= 84.0) & (q[..., 1] < 116.0)
        return box.astype(float)

    belief = FunctionBelief(1.0, np.zeros((200, 200)), lambda q: np.full(q.shape[:-1], 8.0), nlos)
    start = np.array([20.0, 96.0, 30.0])
    for w, crosses, t_s in ((0.0, True, 160.1 / 8.0), (1.0, False, 165.7 / 8.0)):
        fld = compute_time_to_go(belief, goal, grid, MARGIN_M, 15.0, nlos_weight=w)
        assert fld.query(start)[0] == pytest.approx(t_s, rel=0.03), w
        path = fld.descent_path(start, 220.0, 2.0)
        mid = path[np.argmin(np.abs(path[:, 0] - 100.0))]
        assert abs(mid[0] - 100.0) < 2.0
        assert (84.0 <= mid[1] < 116.0) == crosses, (w, mid)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_every_wall_cell_rises_from_each_free_neighbour(seed: int) -> None:
    """Brute force over random blocks (heights 5-60 m, so that layers open and close): each
    blocked, unreached cell is at least ``T + distance / fill speed`` of every reached cell in
    its 26-neighbourhood (fill speed: half the 15 m/s maximum), so the lowest corner of every
    grid cell is a reached one. The former rule lifted only cells below their highest reached
    neighbour; a cell just above it kept its far-side fill, a pit among the walls round it
    (campaign seed 1 test 19; ``tests/planning/test_false_stalls.py``)."""
    rng = np.random.default_rng(seed)
    heights = np.zeros((120, 120))
    for _ in range(40):
        x, y = rng.integers(0, 110, size=2)
        w, d = rng.integers(4, 20, size=2)
        heights[x : x + w, y : y + d] = rng.uniform(5.0, 60.0)
    grid = FieldGrid.for_area(120.0, 120.0, 10.0, 50.0, xy_step_m=4.0, z_step_m=10.0)
    goal = np.array([62.0, 62.0, 50.0])
    heights[50:75, 50:75] = 0.0  # the goal's square stays open
    fld = compute_time_to_go(const_belief(heights, 10.0), goal, grid, MARGIN_M, 15.0)
    T, reached, blocked = fld.time_s, fld.reached, fld.blocked
    step = np.array([grid.xy_step_m, grid.xy_step_m, grid.z_step_m])
    checked = 0
    for i, j, k in np.argwhere(blocked & ~reached):
        lo = np.maximum(np.array([i, j, k]) - 1, 0)
        box = tuple(slice(a, b) for a, b in zip(lo, (i + 2, j + 2, k + 2), strict=True))
        nb = np.argwhere(reached[box]) + lo
        if nb.size == 0:
            continue
        dist = np.linalg.norm((nb - np.array([i, j, k])) * step, axis=1)
        need = float((T[nb[:, 0], nb[:, 1], nb[:, 2]] + dist / 7.5).max())
        assert T[i, j, k] >= min(need, fld.unreachable_time_s) - 1e-9, (i, j, k, T[i, j, k], need)
        checked += 1
    assert checked > 100, checked  # the scene has walls next to free cells


def _via(T: np.ndarray, mask: np.ndarray, cell: tuple[int, int, int], step: np.ndarray) -> np.ndarray:
    """``T + distance / 7.5 m/s`` (the fill speed) from each ``mask`` cell of ``cell``'s 26-neighbourhood."""
    c = np.array(cell)
    lo = np.maximum(c - 1, 0)
    nb = np.argwhere(mask[tuple(slice(a, b + 2) for a, b in zip(lo, c, strict=True))]) + lo
    nb = nb[(nb != c).any(axis=1)]
    return T[nb[:, 0], nb[:, 1], nb[:, 2]] + np.linalg.norm((nb - c) * step, axis=1) / 7.5


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_inside_a_wall_every_cell_is_the_shortest_way_out(seed: int) -> None:
    """Brute force over random blocks, roofs closed by the field's extra clearance: no wall cell
    is a pit; each with no reached neighbour (inside a wall) that any wall cell next to free
    space connects to holds the shortest path through the wall from those at the fill speed,
    i.e. ``min over its wall neighbours of T + distance / fill speed`` (the Bellman equation,
    checked cell by cell), except where matter meets a flyable cell (blocked, but some fine
    cell of it free at its altitude) that has no reached neighbour and a flyable path to one
    (26-connected components, scipy's ``label``): the solid cell there is ``max over such
    neighbours of T + distance / fill speed`` (a solid cell next to free space at least
    that); a solid cell with no reached neighbour rises so from its flyable neighbours next to
    free space as well. The former fill kept the nearest-cell value inside walls, which could
    lie below the raised cells next to free space (campaign seed 0 test 1); its march through
    matter made the cells over a roof lower than the free cells beside them (seed 0 test 12;
    ``tests/planning/test_false_stalls.py``), and the matter behind a flyable face cell lower
    than that cell, through the block from its far face (a UAV escaping the margin of a block
    presumed matter hovered against it: ``tests/planning/test_stalls.py``)."""
    rng = np.random.default_rng(seed)
    heights = np.zeros((120, 120))
    for _ in range(40):
        x, y = rng.integers(0, 110, size=2)
        w, d = rng.integers(4, 20, size=2)
        heights[x : x + w, y : y + d] = rng.uniform(5.0, 60.0)
    heights[50:75, 50:75] = 0.0
    grid = FieldGrid.for_area(120.0, 120.0, 10.0, 50.0, xy_step_m=4.0, z_step_m=10.0)
    fld = compute_time_to_go(
        const_belief(heights, 10.0), np.array([62.0, 62.0, 50.0]), grid, MARGIN_M, 15.0, vertical_extra_m=2.5
    )
    T, reached, blocked, cap = fld.time_s, fld.reached, fld.blocked, fld.unreachable_time_s
    wall = blocked & ~reached
    cube = np.ones((3, 3, 3), dtype=bool)
    edge = wall & ndimage.binary_dilation(reached, cube)
    flyable = wall & ~solid_layers(heights, 1.0, MARGIN_M, grid)
    labels, _ = ndimage.label(flyable, cube)
    way_out = flyable & np.isin(labels, np.unique(labels[flyable & edge]))
    lifts = way_out & ~edge  # flyable cells with a flyable way out and no reached neighbour
    step = np.array([grid.xy_step_m, grid.xy_step_m, grid.z_step_m])
    inside = faces = 0
    for i, j, k in np.argwhere(wall):
        lo = np.maximum(np.array([i, j, k]) - 1, 0)
        box = tuple(slice(a, b) for a, b in zip(lo, (i + 2, j + 2, k + 2), strict=True))
        assert T[box].min() < T[i, j, k] or T[i, j, k] >= cap, (i, j, k)  # no pit
        rise = np.empty(0)
        if not flyable[i, j, k]:
            rise = _via(T, lifts if edge[i, j, k] else way_out, (i, j, k), step)
        if edge[i, j, k]:
            if rise.size:
                assert T[i, j, k] >= min(float(rise.max()), cap) - 1e-12, (i, j, k)
            continue
        if rise.size:
            np.testing.assert_allclose(T[i, j, k], min(float(rise.max()), cap), rtol=1e-12, atol=1e-12)
            faces += 1
        else:
            best = float(_via(T, wall, (i, j, k), step).min())
            np.testing.assert_allclose(T[i, j, k], min(best, cap), rtol=1e-12, atol=1e-12)
            inside += 1
    assert inside > 100, inside  # the scene has walls thicker than one cell
    assert faces > 10, faces  # ... and roofs the extra clearance closes, with matter under them
