"""Soft collision constraints of the MPC (exact L1 penalty on one slack per stage).

When the UAV cannot keep the margin of a box the map just revealed (too fast, too close), the
hard NLP is infeasible and fatrop spends its whole iteration budget in restoration. With the
slacks the NLP is always feasible: the solver returns the least-violating plan quickly, and the
planner's safety gate (exact re-simulation against the inflated raster) decides whether it may
be flown. Where the hard problem is feasible the exact penalty has the same solution.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

from ecaaf.planning.mpc import MpcProblem, MpcSettings, codegen

from ._scene import ALT, AMAX, AREA, BOX, DT, MARGIN, VMAX, N, small_stage_data

SOFT = MpcSettings(soft_collision_weight=10.0)
HARD = MpcSettings()  # the default: hard constraints


@pytest.fixture(autouse=True)
def _fresh_memo() -> Any:
    codegen.forget_solvers()
    yield
    codegen.forget_solvers()


def _solve(settings: MpcSettings, x0: np.ndarray) -> Any:
    prob = MpcProblem(N, DT, AREA, ALT, VMAX, AMAX, 0.0, 1.0, settings)
    warm = (np.tile(x0[:3], (N + 1, 1)), np.tile(x0[3:], (N + 1, 1)), np.zeros((N, 3)))
    return prob.solve(small_stage_data(x0), *warm)


def _clearance(sol: Any) -> np.ndarray:
    """L-inf clearance from the box of every checked point (midpoints and end points)."""
    p, v, a = sol.position_m, sol.velocity_mps, sol.accel_mps2
    pts = np.vstack([p[1:], p[:-1] + v[:-1] * DT / 2 + a * DT**2 / 8])
    x0, y0, x1, y1, h = BOX
    s = np.stack([x0 - pts[:, 0], pts[:, 0] - x1, y0 - pts[:, 1], pts[:, 1] - y1, pts[:, 2] - h], axis=1)
    return np.asarray(s.max(axis=1))


def _assert_dynamics_and_bounds(sol: Any, x0: np.ndarray, tol: float = 1e-4) -> None:
    p, v, a = sol.position_m, sol.velocity_mps, sol.accel_mps2
    np.testing.assert_allclose(np.hstack([p[0], v[0]]), x0, atol=tol)
    np.testing.assert_allclose(p[1:], p[:-1] + v[:-1] * DT + a * DT**2 / 2, atol=tol)
    np.testing.assert_allclose(v[1:], v[:-1] + a * DT, atol=tol)
    assert np.linalg.norm(a, axis=1).max() <= AMAX + tol
    assert np.linalg.norm(v[1:], axis=1).max() <= VMAX + tol


@pytest.mark.parametrize("model", ["face", "lse"])
def test_exact_penalty_keeps_the_hard_solution_where_it_is_feasible(model: str) -> None:
    """10 m before the block at 6 m/s (braking needs 4.5 m: feasible): same plan, no slack."""
    x0 = np.array([30.0, 50.0, 30.0, 6.0, 0.0, 0.0])
    hard = _solve(MpcSettings(collision_model=model, soft_collision_weight=0.0), x0)
    soft = _solve(MpcSettings(collision_model=model, soft_collision_weight=10.0), x0)
    assert hard.stats.success and soft.stats.success
    assert soft.stats.max_slack_m < 1e-3
    # Same optimum: equal objectives; positions agree to what the solver tolerance (1e-3)
    # leaves free along this flat braking valley (measured up to 3.6 cm).
    assert soft.stats.objective == pytest.approx(hard.stats.objective, rel=1e-3, abs=1e-3)
    np.testing.assert_allclose(soft.position_m, hard.position_m, atol=5e-2)
    _assert_dynamics_and_bounds(soft, x0)
    tol = 1e-3 if model == "face" else 1e-3 + np.log(5) / MpcSettings().lse_sharpness_per_m
    assert _clearance(soft).min() >= MARGIN - tol


def test_infeasible_start_is_solved_quickly_and_reports_its_slack() -> None:
    """4 m before the block at 10 m/s: every plan violates the 2 m margin, the hard NLP is
    infeasible. Hand-computed: braking straight on at a_max covers 10 t - 2 t^2 = 4.5 m in the
    first 0.5 s, and sideways the UAV gains at most a_max t^2 / 2 = 0.5 m of the 6 m to the
    block's side: the first stage's end point lies inside the block itself. The soft NLP is
    solved (converged) in fewer iterations than the hard one spends failing, and its slack
    bounds the true violation (the face model's fixed face is conservative)."""
    x0 = np.array([36.0, 50.0, 30.0, 10.0, 0.0, 0.0])
    hard = _solve(HARD, x0)
    soft = _solve(SOFT, x0)
    assert not hard.stats.success
    assert soft.stats.success, soft.stats.status
    assert soft.stats.iterations < hard.stats.iterations
    _assert_dynamics_and_bounds(soft, x0)
    worst = MARGIN - _clearance(soft).min()
    assert worst > MARGIN  # inside the block itself: no plan can avoid that from this state
    assert worst <= soft.stats.max_slack_m + 1e-3


@pytest.mark.parametrize("mode", ["soft", "hard", "hard, soft retry"])
def test_block_revealed_late_is_avoided_by_a_gated_soft_plan(mode: str) -> None:
    """The planner first sees a block (x 120..130 m, above the ceiling) 23 m ahead, at 14 m/s:
    braking needs 14^2 / (2 a_max) = 19.6 m, the safety-inflated face is 20 m away, the MPC's
    margin (safety + sampling allowance, 5 m here) leaves 18 m: the hard NLP is infeasible.
    Hard: fatrop runs to its cap, the LSE retry too, and the planner brakes (a fallback). Soft:
    a plan that dips 1.7 m into the sampling allowance, turns round the block, and passes the
    gate; independently re-integrated, it never enters the inflated block. Hard with the
    planner's soft retry (the default): the same soft plan, after one failed solve.

    At the default iteration cap (40) the soft solve may stop a few iterations short of
    convergence (the time-to-go field's walls rise above their free neighbours, which steepens
    the terminal cost at the face: 41 iterations to the cap, 47 to converge); the planner then
    flies it because it passes the gate. With a cap of 80 the same scene converges, to the same
    plan within 5 cm over its first 4 s (replanning every 0.5 s flies only its start) and
    within 0.5 m at the horizon's end (measured: 3 mm and 0.40 m)."""
    from ecaaf.config import MpcConfig, PlanningConfig, UavConfig
    from ecaaf.planning.planner import OnlinePlanner

    from .._scenes import assert_plan_safe, const_belief

    lower = np.zeros((200, 60))
    lower[120:130, 10:50] = 60.0
    soft = mode == "soft"
    retry = MpcConfig(soft_retry_weight=0.0 if mode == "hard" else SOFT.soft_collision_weight)
    boxes = np.array([[120.0, 10.0, 130.0, 50.0, 60.0]])

    def replan(max_iter: int) -> tuple[Any, OnlinePlanner]:
        settings = SOFT if soft else HARD
        planner = OnlinePlanner(
            PlanningConfig(mpc=retry),
            UavConfig(),
            (200.0, 60.0),
            np.array([180.0, 30.0, 30.0]),
            settings=dataclasses.replace(settings, max_iter=max_iter),
        )
        plan = planner.replan(
            const_belief(lower, 15.0), np.array([97.0, 30.0, 30.0]), np.array([14.0, 0, 0]), 0.0
        )
        assert plan.stats is not None
        assert_plan_safe(plan, boxes, planner.planning.safety_margin_m, planner.uav, planner.area_m)
        return plan, planner

    plan, planner = replan(HARD.max_iter)
    if mode == "hard":
        assert plan.source == "brake" and not plan.stats.success
        assert plan.stats.iterations > 40 and planner.fallbacks["retry_lse"] == 1
        return
    # Flown: the MPC's own plan (converged, or stopped at the cap and passed by the gate).
    assert plan.source == "mpc", plan.reason
    assert plan.stats.success or plan.reason.endswith("passed the safety gate"), plan.reason
    assert 0.5 < plan.stats.max_slack_m < 3.0
    if soft:
        assert plan.stats.iterations <= HARD.max_iter + 1
        assert planner.fallbacks.get("retry_soft", 0) == 0 and planner.fallbacks.get("retry_lse", 0) == 0
    else:
        assert plan.stats.status.startswith("face: 1; soft: ")
        assert planner.fallbacks["retry_soft"] == 1 and planner.fallbacks["retry_lse"] == 0
    converged, _ = replan(2 * HARD.max_iter)
    assert converged.source == "mpc" and converged.stats.success, converged.reason
    assert 0.5 < converged.stats.max_slack_m < 3.0
    gap_m = np.linalg.norm(plan.position_m - converged.position_m, axis=1)
    assert gap_m[:9].max() < 5e-2 and gap_m.max() < 0.5, gap_m


@pytest.mark.parametrize("fade_s", [0.0, 1.0])
def test_nlos_cost_vanishes_at_the_goal(fade_s: float) -> None:
    """Stage k's NLoS cost is scaled by T_k^2 / (T_k^2 + tau^2) (``goal_nlos_fade_s`` = tau):
    hovering at an NLoS goal then costs ~nothing, so a plan gains nothing by arriving late
    (campaign test 18 / ECAAF hovered 13 m from its NLoS goal for 60 s: every plan arrived at
    its horizon's end). Hand-computed: at the goal T_k = eps / s = 1 m / 10 m/s = 0.1 s, so the
    factor is 0.01 / 1.01; without it the NLoS cost is w dt N = 3 * 0.5 * 4 = 6 s."""
    from dataclasses import replace

    from ._scene import ALT, AMAX, AREA, DT, VMAX, N, small_stage_data

    goal = np.array([90.0, 50.0, 30.0])
    settings = MpcSettings(goal_nlos_fade_s=fade_s, compile_models=())
    problem = MpcProblem(N, DT, AREA, ALT, VMAX, AMAX, 3.0, 1.0, settings)
    data = replace(small_stage_data(np.concatenate([goal, np.zeros(3)])), nlos_ref=np.ones(N))
    hover = np.tile(goal, (N + 1, 1))
    sol = problem.solve(data, hover, np.zeros((N + 1, 3)), np.zeros((N, 3)))
    assert sol.stats.success
    assert np.abs(sol.position_m - goal).max() < 1e-3  # it stays at the goal
    regulariser_and_time = (1.0 + 1.0) * 0.1  # terminal cone + progress (rho = 1) at the goal
    nlos = 6.0 * (0.01 / 1.01 if fade_s > 0 else 1.0)
    assert sol.stats.objective == pytest.approx(regulariser_and_time + nlos, abs=2e-3)
