"""Closed-loop safety on random cities, injected solver failures, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from ecaaf.config import PlanningConfig, Scenario, UavConfig, scenario_from_dict
from ecaaf.errors import ConfigError, InputError
from ecaaf.planning.belief import FunctionBelief
from ecaaf.planning.mpc import MpcSettings, MpcSolution, SolveStats
from ecaaf.planning.planner import OnlinePlanner
from ecaaf.world.city import generate_manhattan
from ecaaf.world.stations import street_intersections

from ._scenes import assert_plan_safe, const_belief, fly, small_planner

UAV = UavConfig()


def _varying_belief(city) -> FunctionBelief:
    """Truth obstacles, a speed field with 4-15 m/s bands (forces speed changes mid-flight)."""

    def speed(p: np.ndarray) -> np.ndarray:
        return 9.5 + 5.5 * np.sin(p[..., 0] / 37.0) * np.cos(p[..., 1] / 53.0)

    def nlos(p: np.ndarray) -> np.ndarray:
        return (np.sin(p[..., 0] / 29.0 + p[..., 1] / 41.0) > 0.3).astype(float)

    return FunctionBelief(city.cell_m, city.heights_m, speed, nlos)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_random_cities_plans_are_safe_and_within_bounds(seed: int) -> None:
    sc = Scenario(seed=seed)
    city = generate_manhattan(sc)
    crossings = street_intersections(city)
    rng = np.random.default_rng(seed)
    a, b = crossings[rng.choice(len(crossings), 2, replace=False)]
    start = np.array([a[0], a[1], rng.uniform(15, 45)])
    goal = np.array([b[0], b[1], rng.uniform(15, 45)])
    planner = OnlinePlanner(sc.planning, sc.uav, city.size_m, goal)
    belief = _varying_belief(city)
    margin = sc.planning.safety_margin_m
    checked = []

    def check(plan) -> None:
        assert plan.safe, plan.reason
        assert_plan_safe(plan, city.boxes, margin, sc.uav, city.size_m)
        if plan.source == "mpc":  # the per-stage speed limits hold on the solution itself
            speed = np.linalg.norm(plan.velocity_mps[1:], axis=1)
            assert np.all(speed <= plan.speed_limit_mps + 1e-3)
        checked.append(plan.source)

    path, plans = fly(planner, belief, start, steps=14, on_plan=check)
    assert len(checked) == len(plans) >= 10
    assert checked.count("mpc") >= 0.8 * len(checked), planner.fallbacks
    # It flew (the NLoS term may trade some time-to-go for LoS, so only ask for net progress).
    assert plans[-1].time_to_go_s < plans[0].time_to_go_s
    assert np.linalg.norm(path[-1] - path[0]) > 15.0


def _failed(n: int) -> MpcSolution:
    nan = np.full((n + 1, 3), np.nan)
    return MpcSolution(
        nan, nan, np.full((n, 3), np.nan), SolveStats("injected", "injected failure", False, 0, 0.0, np.nan)
    )


def _inject_failures(planner: OnlinePlanner) -> None:
    """Every solve fails: the primary (face) problem and its soft-constraint and smooth-max retries."""
    for problem in (planner.problem, planner.soft_problem, planner.retry_problem):
        if problem is not None:
            problem.solve = lambda *args, **kw: _failed(planner.N)  # type: ignore[method-assign]


@pytest.mark.parametrize("block", ["ahead", "aside"])
def test_injected_solver_failure_falls_back_and_stays_safe(block: str) -> None:
    """Every solve fails from some step on: the UAV flies the shifted plan while it passes the
    gate, then brakes, and stays clear of a tall block. With the block ahead the last plan ends
    in front of it still moving (the MPC has no terminal braking constraint), so its shifted
    tail enters the margin and the first fallback is braking; aside, the shifted plan is used."""
    area = (200.0, 200.0)
    heights = np.zeros((200, 200))
    y0, y1 = (60, 140) if block == "ahead" else (130, 170)
    heights[120:160, y0:y1] = 80.0
    boxes = np.array([[120.0, float(y0), 160.0, float(y1), 80.0]])
    belief = const_belief(heights, 12.0)
    planner = small_planner(area, np.array([190.0, 100.0, 30.0]))
    start = np.array([40.0, 100.0, 30.0])
    p, v, t = start, np.zeros(3), 0.0
    for _ in range(6):  # fly normally to build up speed towards the block
        plan = planner.replan(belief, p, v, t)
        assert plan.source == "mpc"
        p, v, t = plan.position_m[1], plan.velocity_mps[1], t + 0.5
    assert np.linalg.norm(v) > 5.0
    _inject_failures(planner)
    sources = []
    for _ in range(30):
        plan = planner.replan(belief, p, v, t)
        sources.append(plan.source)
        assert plan.safe and "injected failure" in plan.reason
        assert_plan_safe(plan, boxes, 3.0, UAV, area)
        p, v, t = plan.position_m[1], plan.velocity_mps[1], t + 0.5
    if block == "aside":
        assert sources[0] == "shifted"  # the previous plan is reused first
    assert planner.fallbacks["shifted"] + planner.fallbacks["brake"] == 30
    assert np.linalg.norm(v) < 1e-6  # it came to a hover, outside the block
    if block == "ahead":
        assert p[0] < 120.0 - 3.0


def test_no_previous_plan_and_failure_brakes_to_hover() -> None:
    planner = small_planner((200.0, 200.0), np.array([190.0, 100.0, 30.0]))
    _inject_failures(planner)
    plan = planner.replan(
        const_belief(np.zeros((200, 200)), 10.0),
        np.array([40.0, 100.0, 45.0]),
        np.array([8.0, 0.0, 4.0]),
        0.0,
    )
    assert plan.source == "brake" and plan.safe
    assert np.linalg.norm(plan.velocity_mps[-1]) < 1e-9
    assert plan.position_m[:, 2].max() <= UAV.max_altitude_m
    assert planner.fallbacks["brake"] == 1


def test_over_budget_solve_is_a_fallback() -> None:
    planner = small_planner(
        (200.0, 200.0), np.array([190.0, 100.0, 30.0]), solver_time_budget_s=1e-6, enforce_time_budget=True
    )
    plan = planner.replan(
        const_belief(np.zeros((200, 200)), 10.0), np.array([40.0, 100.0, 30.0]), np.zeros(3), 0.0
    )
    assert plan.source == "brake" and plan.stats is not None
    assert planner.fallbacks["brake"] == 1


# -- bad input -----------------------------------------------------------------------------------
def _block_world() -> tuple[np.ndarray, object]:
    heights = np.zeros((200, 200))
    heights[80:120, 80:120] = 60.0
    return heights, const_belief(heights, 8.0)


@pytest.mark.parametrize(
    ("start", "goal", "match"),
    [
        ((100.0, 100.0, 30.0), (20.0, 20.0, 30.0), "start .* inside a building"),
        ((20.0, 20.0, 30.0), (100.0, 100.0, 30.0), "destination .* inside a building"),
        ((20.0, 20.0, 30.0), (78.5, 100.0, 30.0), "destination .* inside a building"),  # in the margin
        ((-5.0, 20.0, 30.0), (20.0, 150.0, 30.0), "position .* outside the area"),
        ((20.0, 20.0, 80.0), (20.0, 150.0, 30.0), "position altitude 80.0 m is outside"),
    ],
)
def test_bad_start_or_destination(start, goal, match) -> None:
    _, belief = _block_world()
    planner = small_planner((200.0, 200.0), np.array(goal))
    with pytest.raises(InputError, match=match) as err:
        planner.replan(belief, np.array(start), np.zeros(3), 0.0)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize(
    ("goal", "match"), [((250.0, 20.0, 30.0), "outside the area"), ((20.0, 20.0, 51.0), "altitude")]
)
def test_bad_destination_at_construction(goal, match) -> None:
    with pytest.raises(InputError, match=match):
        small_planner((200.0, 200.0), np.array(goal))


def test_unreachable_destination_ends_cleanly() -> None:
    heights = np.zeros((200, 200))
    heights[60:140, 60:140] = 100.0
    heights[80:120, 80:120] = 0.0  # courtyard enclosed by walls above the altitude limit
    planner = small_planner((200.0, 200.0), np.array([100.0, 100.0, 30.0]))
    plan = planner.replan(
        const_belief(heights, 8.0), np.array([20.0, 20.0, 30.0]), np.array([3.0, 0.0, 0.0]), 0.0
    )
    assert plan.unreachable and plan.source == "brake" and plan.safe
    assert "unreachable" in plan.reason
    assert planner.fallbacks["unreachable"] == 1


def test_stalled_mission_ends_instead_of_hovering_forever() -> None:
    planner = small_planner(
        (200.0, 200.0), np.array([180.0, 100.0, 30.0]), {"safety": {"stall_window_s": 3.0}}
    )
    frozen = FunctionBelief(
        1.0, np.zeros((200, 200)), lambda p: np.zeros(p.shape[:-1]), lambda p: np.zeros(p.shape[:-1])
    )
    _, plans = fly(planner, frozen, np.array([20.0, 100.0, 30.0]), steps=20)
    # A stall is no verdict on the destination (the field reaches it): "stalled", not "unreachable".
    assert plans[-1].stalled and not plans[-1].unreachable and "no progress" in plans[-1].reason
    assert planner.fallbacks["stalled"] == 1 and planner.fallbacks["unreachable"] == 0
    state = planner.state()
    assert state is not None and state.field_reaches_position
    assert state.goal_distance_m == pytest.approx(
        float(np.linalg.norm(planner.goal_m - plans[-1].position_m[0]))
    )
    assert len(plans) < 20


@pytest.mark.parametrize("horizon", [0.0, -1.0])
def test_non_positive_horizon(horizon: float) -> None:
    with pytest.raises(ConfigError, match="horizon_s"):
        scenario_from_dict({"planning": {"horizon_s": horizon}})
    bad = PlanningConfig().model_copy(update={"horizon_s": horizon})  # unvalidated
    with pytest.raises(InputError, match="horizon_s"):
        OnlinePlanner(bad, UAV, (200.0, 200.0), np.array([100.0, 100.0, 30.0]))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"collision_model": "lsee"}, r"MpcSettings.collision_model must be one of \('face', 'lse'\)"),
        ({"solver": "snopt"}, "MpcSettings.solver must be one of"),
        ({"warm_start": "cold"}, "MpcSettings.warm_start must be one of"),
        ({"max_iter": 0}, r"MpcSettings.max_iter must be an integer in \[1, 10000\]"),
        ({"max_buildings": 2.5}, "MpcSettings.max_buildings must be an integer"),
        ({"tol": 0.0}, "MpcSettings.tol must be a finite number > 0"),
        ({"accel_weight": float("nan")}, "MpcSettings.accel_weight must be a finite number >= 0"),
        ({"compile_models": ("face", "smooth")}, "MpcSettings.compile_models may only name"),
    ],
)
def test_bad_mpc_settings_are_refused_by_name(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(InputError, match=match):
        MpcSettings(**kwargs)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("section", "attr", "value", "match"),
    [
        ("field", "speed_floor_mps", 0.0, r"planning.field.speed_floor_mps: .*greater than 0"),
        ("mpc", "soft_retry_weight", -1.0, r"planning.mpc.soft_retry_weight: .*greater than or equal to 0"),
        ("safety", "box_window_m", float("inf"), r"planning.safety.box_window_m"),
        ("field", "field_nlos_weight", -0.5, r"planning.field.field_nlos_weight"),
        (
            "field",
            "field_refresh_every",
            0,
            r"planning.field.field_refresh_every: .*greater than or equal to 1",
        ),
    ],
)
def test_bad_planner_constants_are_refused_by_name(
    section: str, attr: str, value: object, match: str
) -> None:
    with pytest.raises(ConfigError, match=match):
        scenario_from_dict({"planning": {section: {attr: value}}})


@pytest.mark.parametrize("failing", [("problem",), ("problem", "soft_problem")])
def test_face_model_failure_is_retried_with_soft_then_smooth_max_models(failing: tuple[str, ...]) -> None:
    """A failed face solve is retried with soft collision constraints (compiled, cheap), and
    when that fails too, with the smooth-max (LSE) model."""
    planner = small_planner((200.0, 200.0), np.array([190.0, 100.0, 30.0]))
    assert planner.retry_problem is not None and planner.soft_problem is not None
    for name in failing:
        getattr(planner, name).solve = lambda *args, **kw: _failed(planner.N)
    plan = planner.replan(
        const_belief(np.zeros((200, 200)), 10.0), np.array([40.0, 100.0, 30.0]), np.zeros(3), 0.0
    )
    assert plan.source == "mpc" and plan.safe and plan.stats is not None
    assert planner.fallbacks["retry_soft"] == 1
    if len(failing) == 1:
        assert plan.stats.status.startswith("face: injected failure; soft: ")
        assert planner.fallbacks["retry_lse"] == 0
    else:
        assert plan.stats.status.startswith("face: injected failure; soft: injected failure; lse: ")
        assert planner.fallbacks["retry_lse"] == 1


def test_converged_plan_cutting_a_box_is_retried_with_faces_from_itself() -> None:
    """A converged face solve that cuts the corner of an inflated box (its fixed faces looked
    elsewhere) is solved again with the faces re-chosen from that plan, before the LSE model."""
    from ecaaf.planning.trajectory import simulate

    heights = np.zeros((200, 200))
    heights[100:120, 80:103] = 150.0  # a block the straight line y = 100 cuts near its north face
    planner = small_planner((200.0, 200.0), np.array([190.0, 100.0, 30.0]))
    real_solve, calls = planner.problem.solve, []
    p0 = np.array([60.0, 100.0, 30.0])
    accel = np.zeros((planner.N, 3))
    accel[:6, 0] = 3.0  # straight east into the block at ~9 m/s
    straight, vel = simulate(p0, np.zeros(3), accel, planner.dt)

    def straight_then_real(data, warm_p, warm_v, warm_a):
        calls.append(warm_p.copy())
        if len(calls) > 1:
            return real_solve(data, warm_p, warm_v, warm_a)
        return MpcSolution(straight, vel, accel, SolveStats("injected", "0", True, 5, 0.0, 1.0))

    planner.problem.solve = straight_then_real  # type: ignore[method-assign]
    plan = planner.replan(const_belief(heights, 10.0), p0, np.zeros(3), 0.0)
    assert len(calls) == 2 and planner.fallbacks["retry_face"] == 1
    assert np.array_equal(calls[1], straight)  # the retry starts from the rejected plan
    assert plan.source == "mpc" and plan.safe and "face again" in plan.stats.status
    assert planner.fallbacks["retry_lse"] == 0
    boxes = np.array([[100.0, 80.0, 120.0, 103.0, 150.0]])
    assert_plan_safe(plan, boxes, planner.planning.safety_margin_m, planner.uav, (200.0, 200.0))
