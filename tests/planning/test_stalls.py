"""Stall mechanisms of the 20-test campaign (issues 5/6), reproduced in small hand-built scenes.

Each test rebuilds one mechanism that ended a campaign mission "unreachable" although the
destination was reachable in the true city; the notes name the campaign case.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import pytest

from ecaaf.planning.belief import FloatArray
from ecaaf.planning.safety import building_boxes, face_distance_m

from ._scenes import fly, small_planner


@dataclass(eq=False)
class CautiousBelief:
    """An exploring belief: proven lower bounds plus the cautious raster the planner uses near
    the UAV (as ``ecaaf.planning.strategies._ExploringBelief`` provides), all cells observed."""

    cell_m: float
    obstacle_heights_m: FloatArray
    cautious_m: FloatArray
    speed_mps: float = 10.0

    def cautious_heights_m(self, margin_m: float, window: tuple[slice, slice] | None = None) -> FloatArray:
        return self.cautious_m if window is None else self.cautious_m[window]

    @property
    def observed_mask(self) -> FloatArray:
        return np.ones(self.obstacle_heights_m.shape, dtype=bool)

    def predicted_speed_limit_mps(self, xyz_m: FloatArray) -> FloatArray:
        return np.full(np.asarray(xyz_m).shape[:-1], self.speed_mps)

    def predicted_nlos(self, xyz_m: FloatArray) -> FloatArray:
        return np.zeros(np.asarray(xyz_m).shape[:-1])


def _street_with_crossed_ramp() -> tuple[FloatArray, FloatArray]:
    """A 20 m street (y in [22, 42)) between two blocks whose facing walls were hit at 48 m
    (top never seen: the cautious raster holds them at the 150 m prior). The street ahead of
    the UAV (x in [60, 100)) was only crossed above by camera rays, never its ground: its
    cautious height is ``upper - margin``, a ramp 8..20 m (campaign tests 8 ECAAF, 6 Baseline).
    """
    lower = np.zeros((160, 64))
    lower[:, 21] = lower[:, 42] = 48.0
    cautious = lower.copy()
    cautious[:, 21] = cautious[:, 42] = 150.0
    x = np.arange(60, 100)
    cautious[60:100, 22:42] = (8.0 + 0.3 * (x - 60))[:, None]
    return lower, cautious


def test_boxes_do_not_join_walls_and_crossed_street_cells() -> None:
    _, cautious = _street_with_crossed_ramp()
    boxes = building_boxes(cautious, 1.0, min_height_m=7.0)
    # The UAV flies 17 m above the ramp's top: no box closes the street there ...
    over = np.array([[x, 32.0, 37.0] for x in range(55, 105, 5)])
    assert face_distance_m(boxes, over).min() >= 3.0
    # ... and no box reaches into the street cells that are free (x < 60).
    west = np.array([[50.0, 32.0, 10.0]])
    assert face_distance_m(boxes, west).min() >= 10.0


def test_street_crossed_above_is_flown_over_not_parked_at() -> None:
    """Before the height bands, a 150 m box spanning the street over the ramp closed it to the
    MPC while the field led through it: the UAV parked or every solve failed (campaign test 6,
    Baseline: 60 s at (163, 174, 49.6); test 8, ECAAF: 60 s at (313, 56))."""
    lower, cautious = _street_with_crossed_ramp()
    belief = CautiousBelief(1.0, lower, cautious)
    planner = small_planner((160.0, 64.0), np.array([20.0, 32.0, 30.0]))
    start = np.array([115.0, 32.0, 37.0])
    path, plans = fly(planner, belief, start, steps=16)
    assert path[-1][0] < 55.0, (path[-1], [p.reason for p in plans[-3:]])
    assert all(p.safe for p in plans)


@pytest.mark.parametrize("seed", range(6))
def test_band_rectangles_cover_exactly_and_never_raise_a_cell_much(seed: int) -> None:
    """Random rasters of walls, crossed ramps and free cells: the boxes cover every occupied
    cell (clearing them clears the raster), no free cell, and raise no cell by more than one
    band unless it is a wall the UAV cannot overfly anyway."""
    rng = np.random.default_rng(seed)
    h = np.zeros((40, 30))
    for _ in range(6):
        i, j = rng.integers(0, 35), rng.integers(0, 25)
        h[i : i + rng.integers(2, 8), j : j + rng.integers(2, 8)] = rng.choice([12.0, 25.0, 44.0, 150.0])
    ramp = rng.uniform(0, 30, size=h.shape)
    h = np.where((h == 0) & (rng.random(h.shape) < 0.5), ramp, h)
    band, wall, floor = 5.0, 47.0, 7.0
    boxes = building_boxes(h, 1.0, min_height_m=floor, wall_height_m=wall, band_m=band)
    cover = np.zeros(h.shape, dtype=int)
    raised = np.zeros(h.shape)
    for x0, y0, x1, y1, top in boxes:
        sl = (slice(int(x0), int(x1)), slice(int(y0), int(y1)))
        cover[sl] += 1
        raised[sl] = top
    occupied = h > floor
    assert np.array_equal(cover, occupied.astype(int))  # exact cover, no overlaps, no free cell
    assert np.all(raised[occupied] >= h[occupied])
    over = raised - h
    tall = h >= wall
    assert np.all(over[occupied & ~tall] < band), over[occupied & ~tall].max()
    assert np.all(raised[tall] >= wall)


def test_destination_under_a_column_crossed_above_is_not_a_building() -> None:
    """The goal's column crossed by rays at 36 m (cautious 33 m > the goal's 30 m) within the
    cautious radius ended the mission "destination lies inside a mapped building" 50 m short of
    a free destination (campaign tests 16 and 18, ECAAF)."""
    lower = np.zeros((120, 120))
    cautious = lower.copy()
    cautious[80:100, 80:100] = 33.0
    belief = CautiousBelief(1.0, lower, cautious)
    planner = small_planner((120.0, 120.0), np.array([90.0, 90.0, 30.0]))
    plan = planner.replan(belief, np.array([60.0, 60.0, 45.0]), np.zeros(3), 0.0)  # type: ignore[arg-type]
    assert not plan.unreachable, plan.reason
    assert plan.source == "mpc" and plan.safe
    # A destination inside proven matter still ends the mission cleanly.
    lower[88:93, 88:93] = 40.0
    plan = planner.replan(belief, plan.position_m[1], plan.velocity_mps[1], 0.5)  # type: ignore[arg-type]
    assert plan.unreachable and "inside a mapped building" in plan.reason


@dataclass(eq=False)
class ObservedBelief(CautiousBelief):
    """A CautiousBelief with an explicit observed mask (the camera's evidence, fixed here)."""

    observed: FloatArray = None  # type: ignore[assignment]

    @property
    def observed_mask(self) -> FloatArray:
        return self.observed


def _hidden_block() -> ObservedBelief:
    """A block (x in [30, 62), y in [28, 52)) whose street-facing cell column x = 62 the noisy
    onboard SLAM mapped as ground: the camera's rays end on it, so the cells behind it stay
    unobserved however long the UAV looks (campaign test 8, Baseline)."""
    lower = np.zeros((120, 80))
    observed = np.ones((120, 80), dtype=bool)
    observed[30:62, 28:52] = False
    return ObservedBelief(1.0, lower, lower.copy(), 3.0, observed)


def test_unknown_space_that_stays_unobserved_is_routed_around() -> None:
    belief = _hidden_block()
    planner = small_planner((120.0, 80.0), np.array([10.0, 40.0, 30.0]))
    path, plans = fly(planner, belief, np.array([66.0, 36.0, 18.0]), steps=140)
    assert not plans[-1].unreachable, plans[-1].reason
    assert np.linalg.norm(path[-1] - planner.goal_m) < 3.0, (path[-1], plans[-1].reason)
    # Never inside the unobserved block: the gate's rule holds throughout.
    inside = (path[:, 0] >= 30) & (path[:, 0] < 62) & (path[:, 1] >= 28) & (path[:, 1] < 52)
    assert not inside.any()
    assert any("taken as matter" in p.reason for p in plans)


def test_unknown_space_is_not_presumed_while_the_uav_moves_on() -> None:
    """No presumption from a brief hold: the optimistic field stands while the map can grow."""
    belief = _hidden_block()
    belief.observed[30:62, 28:52] = True  # the camera saw the block's street: nothing held back
    planner = small_planner((120.0, 80.0), np.array([10.0, 40.0, 30.0]))
    _, plans = fly(planner, belief, np.array([66.0, 40.0, 18.0]), steps=12)
    assert planner.fields.presumed is None and not any("taken as matter" in p.reason for p in plans)


def test_goal_ringed_by_columns_crossed_above_is_still_reachable() -> None:
    """Within the cautious radius, street columns round the goal crossed above at 49 m (cautious
    46 m) closed the goal ball in every field layer: "destination unreachable" 40 m short of a
    free goal (campaign test 5, ECAAF, after the box fix changed its route). Only proven matter
    may make the destination unreachable; the gate still keeps the cautious raster."""
    lower = np.zeros((120, 120))
    lower[:, 50] = lower[:, 70] = 48.0  # street y in (50, 70), walls of unseen height
    cautious = lower.copy()
    cautious[:, 50] = cautious[:, 70] = 150.0
    x, y = np.meshgrid(np.arange(120) + 0.5, np.arange(120) + 0.5, indexing="ij")
    ring = (np.hypot(x - 90.0, y - 60.0) > 8.0) & (x > 70) & (x < 110) & (y > 51) & (y < 70)
    cautious[ring] = 46.0
    belief = CautiousBelief(1.0, lower, cautious)
    planner = small_planner((120.0, 120.0), np.array([90.0, 60.0, 30.0]))
    plan = planner.replan(belief, np.array([62.0, 60.0, 40.0]), np.zeros(3), 0.0)  # type: ignore[arg-type]
    assert not plan.unreachable, plan.reason
    assert plan.safe and plan.time_to_go_s < 30.0


@pytest.mark.parametrize("measured_vx", [-2.9, -5.0, -0.5])
def test_braking_plan_is_not_re_simulated_into_reverse_flight(measured_vx: float) -> None:
    """After a braking fallback the UAV was flown time-scaled: its measured speed is lower than
    the braking plan's. Campaign test 6, ECAAF: the limit fell from 10.7 to 3 m/s at the edge of
    the NLoS zone; the braking plan from -8.4 m/s, shifted and re-simulated from -2.9 m/s,
    became a 3-5 m/s drift 46 m *away* from the goal, and the MPC followed that warm start.
    The warm start and the shifted fallback must brake the measured velocity to hover."""
    from ecaaf.planning.trajectory import braking_accels, shifted_accels, simulate
    from ecaaf.planning.warmstart import warm_start

    from ._scenes import const_belief, replan_context

    planner = small_planner((200.0, 60.0), np.array([10.0, 30.0, 30.0]))
    belief = const_belief(np.zeros((200, 60)), 10.0)
    p_brake = np.array([150.0, 30.0, 30.0])
    v_brake = np.array([-8.4, 0.0, 0.0])
    first = planner.replan(belief, p_brake, v_brake, 0.0)  # builds the field
    a_max = planner.uav.max_accel_mps2
    acc = braking_accels(v_brake, planner.N, planner.dt, a_max)
    pos, vel = simulate(p_brake, v_brake, acc, planner.dt)
    prev = dataclasses.replace(first, position_m=pos, velocity_mps=vel, accel_mps2=acc, source="brake")
    # half a period later, time-scaled: slower than the plan and a little short of its stage 1
    v0 = np.array([measured_vx, 0.0, 0.0])
    p0 = p_brake + np.array([-2.5, 0.0, 0.0])
    _, wv, _ = warm_start(replan_context(planner, belief, p0, v0, 0.5, prev), planner.horizon)
    head = shifted_accels(prev, 0.5, p0, v0, a_max)
    assert head is not None
    _, hv = simulate(p0, v0, head, planner.dt)
    # braking never reverses the velocity, ends at hover, at most a_max
    assert (hv[:, 0] <= 1e-9).all(), hv[:, 0].max()
    assert np.linalg.norm(hv[-1]) < 1e-9
    assert np.linalg.norm(head, axis=1).max() <= a_max + 1e-9
    # the warm start (braking + -grad T tail towards the goal in -x) never flies away east
    assert (wv[:, 0] <= 1e-6).all(), wv[:, 0].max()


@pytest.mark.parametrize("time_only_field", [True, False])
def test_route_crossing_nlos_is_flown_not_hung_back_before(time_only_field: bool) -> None:
    """A corridor whose only route crosses an NLoS stretch (60 m, every altitude, same speed),
    NLoS weight 3. With a time-only field the NLoS was charged only while inside the horizon:
    entering it cost 3 s per second, the terminal time-to-go saved only 1 s per second, so the
    MPC hung back in LoS just short of it, solve after solve (campaign tests 8 / Baseline, 13
    and 18 / ECAAF stalled this way). With the field's slowness (1 + w n) / v the terminal cost
    charges the NLoS any route pays, and the UAV crosses at once: 230 m at ~10 m/s. Since the
    acceleration regulariser went 1e-3 -> 3e-2 the time-only field no longer hangs back here
    either, but it crosses later (x = 134 m at 15 s)."""
    from ecaaf.planning.belief import FunctionBelief

    nlos = lambda p: ((p[..., 0] > 100.0) & (p[..., 0] < 160.0)).astype(float)  # noqa: E731
    belief = FunctionBelief(1.0, np.zeros((300, 40)), lambda p: np.full(p.shape[:-1], 10.0), nlos)
    options = {"field": {"field_nlos_weight": 0.0}} if time_only_field else None
    planner = small_planner((300.0, 40.0), np.array([20.0, 20.0, 30.0]), options, nlos_weight=3.0)
    path, _ = fly(planner, belief, np.array([250.0, 20.0, 30.0]), steps=50)
    if time_only_field:
        assert path[-1, 0] < 100.0, path[::5, 0]  # across the NLoS stretch within 25 s
    else:
        assert path[30, 0] < 125.0, path[::5, 0]  # past the NLoS stretch's middle (130 m) by 15 s
        assert np.linalg.norm(path[-1] - planner.goal_m) < 3.0


def _stall_times(path_xy_m, detour_at_s: float | None = None, window_s: float = 60.0) -> list[float]:
    """Replans every 1 s along ``path_xy_m(t)``; T = distance to (300, 50) m at 1 m/s, plus
    150 s once the map revealed a detour at ``detour_at_s``. The times the stall rule fires."""
    from ecaaf.planning.planner import StallClock

    clock = StallClock(window_s, 10.0)
    fired = []
    for t in np.arange(0.0, 300.0, 1.0):
        p = np.array([*path_xy_m(t), 30.0])
        ttg = float(np.hypot(300.0 - p[0], 50.0 - p[1])) + (
            150.0 if detour_at_s and t >= detour_at_s else 0.0
        )
        if clock.stalled(p, ttg, float(t)):
            fired.append(float(t))
    return fired


def test_stall_rule_counts_progress_and_new_ground() -> None:
    """A UAV that flies on over new ground is not stalled when the map reveals a detour and T
    jumps above every value seen before (campaign tests 12 and 13 / ECAAF: the best-T-ever
    record never fell back and the window ran out in flight), nor when it turns back out of a
    dead end (T rises); hovering, or shuttling over ground already flown (test 12 / ECAAF
    shuttled along one street for 10 min), stalls one window after the last progress."""
    assert _stall_times(lambda t: (1.0 * t, 50.0 + 0.5 * t), detour_at_s=20.0) == []
    assert _stall_times(lambda t: (min(t, 100.0), 50.0 + max(t - 100.0, 0.0)), detour_at_s=100.0) == []
    hover = _stall_times(lambda t: (min(t, 30.0), 50.0))
    assert hover and 88.0 <= hover[0] <= 91.0  # still since 30 s: < 1 s progress in 60 s
    shuttle = _stall_times(lambda t: (100.0 + 40.0 * np.sin(2 * np.pi * t / 80.0), 50.0))
    # New ground ends at x = 60 m (t = 60 s); the pass back to x = 140 m still sets new bests
    # (to t = 100 s); one window later it stalls, although it keeps moving.
    assert shuttle and 158.0 <= shuttle[0] <= 162.0


def test_cautious_rule_stays_where_the_uav_has_been() -> None:
    """A street closed by walls of unseen height (cautious raster 150 m, proven 20 m) stays
    closed in the step belief after the UAV turned away from it; without the sticky rule it
    reopened beyond the cautious radius and the UAV came back to it (campaign test 12 / ECAAF
    shuttled between two such streets for 10 min)."""
    lower = np.zeros((200, 120))
    lower[100:104, 40:80] = 20.0  # wall tops never seen: proven 20 m ...
    cautious = lower.copy()
    cautious[100:104, 40:80] = 150.0  # ... cautious: the prior's height limit
    belief = CautiousBelief(1.0, lower, cautious)
    planner = small_planner((200.0, 120.0), np.array([190.0, 60.0, 30.0]))
    near = planner.fields.step_belief(belief, np.array([90.0, 60.0, 30.0]))  # type: ignore[arg-type]
    assert np.all(np.asarray(near.obstacle_heights_m)[100:104, 40:80] == 150.0)
    away = planner.fields.step_belief(belief, np.array([20.0, 60.0, 30.0]))  # type: ignore[arg-type]
    wall = np.asarray(away.obstacle_heights_m)[100:104, 40:80]
    assert np.all(wall == 150.0)
    # Cells the UAV has never been near keep the optimistic lower bounds either way.
    assert np.asarray(away.obstacle_heights_m)[180:, :].max() == 0.0


@pytest.mark.parametrize("slot_open", [True, False])
def test_slot_along_the_area_edge_is_not_declared_unreachable(slot_open: bool) -> None:
    """A 3 m slot between a wall's margin and the area's edge is open in the exact raster but
    closed in the 4 m field (campaign test 14 / ECAAF ended "unreachable" in one, 40 m from its
    goal): the planner checks the exact raster's connectivity before ending the mission; a slot
    closed at both ends still ends it."""
    from ecaaf.planning.planner import connected_in_raster
    from ecaaf.planning.raster import inflated_heights_m

    from ._scenes import const_belief

    heights = np.zeros((100, 200))
    heights[6:12, 60:140] = 45.0  # a wall 6 m from the west edge; the slot x < 3 m stays free
    if not slot_open:
        heights[0:12, 55:60] = heights[0:12, 140:145] = 45.0
    goal = np.array([50.0, 190.0, 30.0])
    start = np.array([1.5, 70.0, 30.0])
    planner = small_planner((100.0, 200.0), goal)
    belief = const_belief(heights, 10.0)
    infl = inflated_heights_m(heights, 1.0, planner.planning.safety_margin_m)
    assert infl[1, 70] < start[2]  # the UAV's own cell is free
    plan = planner.replan(belief, start, np.zeros(3), 0.0)
    assert planner.field is not None and not planner.field.is_reachable(start, 3)  # coarse: closed
    connected = connected_in_raster(
        start, infl, 1.0, planner.field, planner.planning.field.fine_reach_radius_m
    )
    assert connected == slot_open
    assert plan.unreachable == (not slot_open), plan.reason


def test_the_destinations_street_is_street_for_every_valid_destination() -> None:
    """The cells the planner takes as the destination's street (``goal_street_cells``) are street
    in the true city for every destination that the endpoints' check (``valid_cells`` with the
    safety margin as clearance) admits: random block rasters, every valid cell, random points
    in it; and the disc reaches past the margin (it must cover every cell whose inflation could
    block the destination)."""
    from ecaaf.experiments.endpoints import valid_cells
    from ecaaf.world.city import City

    rng = np.random.default_rng(5)
    cell = 2.0
    checked = 0
    for _ in range(12):
        heights = np.where(rng.random((40, 40)) < 0.15, rng.uniform(10.0, 60.0, (40, 40)), 0.0)
        city = City(cell_m=cell, heights_m=heights, boxes=np.zeros((0, 5)))
        planner = small_planner((80.0, 80.0), np.array([40.0, 40.0, 30.0]))
        margin = planner.planning.safety_margin_m
        ok = valid_cells(city, margin)
        for ix, iy in zip(*np.nonzero(ok), strict=True):
            goal = np.array([(ix + rng.random()) * cell, (iy + rng.random()) * cell, 30.0])
            planner.fields.goal_m = goal
            gi, gj = planner.fields.goal_street_cells(cell, heights.shape)
            assert np.all(heights[gi, gj] <= 0.0), (ix, iy)
            # Every cell any point of which lies within the margin of the destination is in it.
            x0, y0 = np.meshgrid(np.arange(40) * cell, np.arange(40) * cell, indexing="ij")
            dx = np.maximum(np.maximum(x0 - goal[0], goal[0] - (x0 + cell)), 0.0)
            dy = np.maximum(np.maximum(y0 - goal[1], goal[1] - (y0 + cell)), 0.0)
            within = np.hypot(dx, dy) < margin
            disc = np.zeros(heights.shape, dtype=bool)
            disc[gi, gj] = True
            assert np.all(disc[within])
            checked += 1
    assert checked > 100


def test_a_street_crossed_above_round_the_destination_is_no_roof() -> None:
    """Round the destination a column merely crossed above (proven 0 m, cautious raster
    ``upper - margin`` = 26.5 m) is street in the step belief, a wall hit there keeps its
    cautious height, and the same crossed column farther away keeps the cautious rule
    (campaign seed 1 test 8 / ECAAF hovered 17 m above its destination: the street round it was
    seen only over a 35 m wall, below the sight line)."""
    lower = np.zeros((100, 100))
    cautious = np.full((100, 100), 26.5)  # every column crossed above at 29.5 m
    lower[52, 50], cautious[52, 50] = 20.0, 150.0  # a wall hit 4 m from the destination
    belief = CautiousBelief(1.0, lower, cautious)
    goal = np.array([50.5, 50.5, 30.0])
    planner = small_planner((100.0, 100.0), goal)
    heights = np.asarray(planner.fields.step_belief(belief, goal).obstacle_heights_m)  # type: ignore[arg-type]
    r = planner.planning.safety_margin_m + np.sqrt(2.0)
    x = np.arange(100) + 0.5
    d = np.hypot(x[:, None] - 50.5, x[None, :] - 50.5)
    disc = d < r
    disc[52, 50] = False
    assert np.all(heights[disc] == 0.0)
    assert heights[52, 50] == 150.0
    ring = (d >= r) & (d < planner.fields.cautious_radius_m - 2.0)
    assert ring.any() and np.all(heights[ring] == 26.5)
