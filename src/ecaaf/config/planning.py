"""The online-planning section and its parts: time-to-go field, MPC, obstacles and safety, and the
``ecaaf-plus`` explorer's constants.

``[planning]`` holds the paper's planning settings (horizon, stage length, replanning period,
safety margin, NLoS weight) and the solver choices; ``[planning.field]``, ``[planning.mpc]`` and
``[planning.safety]`` hold the algorithm constants of :mod:`ecaaf.planning` (the time-to-go field,
the MPC, the obstacle boxes and the safety rules); ``[planning.plus]`` those of the ``ecaaf-plus``
strategies (:mod:`ecaaf.planning.explorer`). The paper (Sec. V-A) refers its MPC's
algorithm parameters to Zhu & Alonso-Mora (ICRA 2020) without giving values; the formulation here
is this project's own (:mod:`ecaaf.planning.mpc`), so these constants are design choices, several
of them measured (``docs/planning.md``).

Machine settings that cannot change a result (the C compiler and the cache directory of the
compiled MPC) are not part of the Scenario: they come from ``$CC`` and ``$ECAAF_MPC_CACHE``.
"""

from __future__ import annotations

import itertools
import math
from typing import Literal

from pydantic import Field, model_validator

from ecaaf.config._base import Section

#: The MPC's NLP solvers, collision models and primal warm starts (``planning.mpc``).
MpcSolver = Literal["fatrop", "ipopt"]
CollisionModel = Literal["face", "lse"]
WarmStart = Literal["retimed", "consistent", "consistent_guess_only", "given"]


class FieldConfig(Section):
    """The time-to-go field T(p) (3D fast marching on a coarse grid) and when it is recomputed."""

    xy_step_m: float = Field(
        4.0,
        gt=0,
        le=100,
        description="Horizontal cell size of the time-to-go field's grid, m; the planner needs a "
        "whole number of area.cell_m (design choice: 4 m, 100 x 100 cells on the 400 m area).",
    )
    z_step_m: float = Field(
        10.0,
        gt=0,
        le=100,
        description="Largest vertical spacing of the field's altitude layers, m; the layers divide "
        "[uav.min_altitude_m, uav.max_altitude_m] evenly (design choice: 10 m, 5 layers up to 50 m).",
    )
    speed_floor_mps: float = Field(
        0.5,
        gt=0,
        le=100,
        description="Lowest speed the field marches at, m/s: the belief's predicted speed limit is "
        "clipped to [speed_floor_mps, uav.max_speed_mps]; it also floors the current speed limit "
        "that caps the MPC's first stages (design choice).",
    )
    field_refresh_every: int = Field(
        6,
        ge=1,
        le=10_000,
        description="Replanning steps one field serves at most, steps (1 = recompute every step); "
        "recomputed earlier when the UAV escapes a margin, the previous step fell back, or a newly "
        "blocked cell lies on the route (design choice).",
    )
    route_check_m: float = Field(
        600.0,
        gt=0,
        le=100_000,
        description="Length of the descent path -grad T from the UAV that is checked for newly "
        "blocked cells before a field is reused, m (design choice: the whole route on the 400 m area).",
    )
    field_vertical_extra_m: float = Field(
        2.5,
        ge=0,
        le=100,
        description="Extra clearance over roofs in the field's blocked layers, m: the MPC's margin "
        "exceeds the safety margin by the distance flown between checked samples, so a roof the "
        "field overflies with less is a wall to the MPC (design choice).",
    )
    field_nlos_weight: float | None = Field(
        None,
        ge=0,
        le=1000,
        description="NLoS weight w of the field's slowness (1 + w n) / s, 1; unset = planning."
        "nlos_weight (T is then the cost-to-go of the MPC's own objective), 0 = time only "
        "(design choice: unset).",
    )
    fine_reach_radius_m: float = Field(
        40.0,
        ge=0,
        le=10_000,
        description="Radius of the exact-raster reachability check, m: where the coarse field "
        "finds the destination unreachable from the UAV, the UAV's free raster cells within this "
        "radius (4-connected, at its altitude) that reach a field cell connected to the goal keep "
        "the mission going (design choice).",
    )
    window_m: float = Field(
        400.0,
        gt=0,
        le=100_000,
        description="Side of the square window round the UAV on which the field is solved at "
        "xy_step_m, m; beyond it a coarse field of the whole area prices the window's edge; a "
        "window at least the area's size is the whole-area field. At least 2 x uav.max_speed_mps "
        "x planning.horizon_s where it is smaller than the area (design choice: 400 m, the default "
        "area; docs/planning.md).",
    )
    coarse_factor: int = Field(
        4,
        ge=2,
        le=64,
        description="Side of the cells of the coarse whole-area field that prices the window's "
        "edge, in xy_step_m cells (design choice: 4, 16 m cells, under half the default city's "
        "41 m blocks, so that every block keeps a blocked coarse cell; docs/planning.md).",
    )
    coarse_refresh_every: int = Field(
        20,
        ge=1,
        le=100_000,
        description="Replanning steps one coarse field serves at most, steps; recomputed earlier "
        "when the obstacle raster changed outside the window (design choice: 20 steps, 10 s at the "
        "default period, one MPC horizon: the edge's speed and NLoS prices are never older; "
        "docs/planning.md).",
    )


class MpcConfig(Section):
    """The MPC's NLP (weights, local models, solver) and the planner's retries when a solve fails."""

    max_buildings: int = Field(
        8,
        ge=1,
        le=64,
        description="Buildings (boxes) nearest to the horizon's path whose collision constraints "
        "enter the NLP, count (design choice).",
    )
    lse_sharpness_per_m: float = Field(
        4.0,
        gt=0,
        le=1000,
        description="Sharpness kappa of the smooth-max (LSE) collision model, 1/m: it underestimates "
        "the largest face distance by at most log(5) / kappa (design choice).",
    )
    progress_weight: float = Field(
        1.0,
        ge=0,
        le=1000,
        description="Weight rho of the stage-progress term (rho / N) sum_k T_k(p_k) beside the "
        "terminal time-to-go, 1 (design choice).",
    )
    accel_weight: float = Field(
        3.0e-2,
        ge=0,
        le=1000,
        description="Acceleration regulariser eps of eps sum_k dt |a_k|^2, s per (m/s^2)^2 s "
        "(design choice, measured: docs/planning.md).",
    )
    nlos_radius_m: float = Field(
        10.0,
        gt=0,
        le=1000,
        description="Radius rho of the neighbourhood of a warm-start point within which the local "
        "NLoS model's gradient term acts (envelope exp(-|d|^2 / (2 rho^2))), m (design choice).",
    )
    goal_nlos_fade_s: float = Field(
        1.0,
        ge=0,
        le=1000,
        description="Goal fade tau: a stage's NLoS cost is scaled by T^2 / (T^2 + tau^2) of its "
        "time-to-go T, so that waiting at an NLoS goal is free, s; 0 = off (design choice, "
        "measured: docs/planning.md).",
    )
    cone_smoothing_m: float = Field(
        1.0,
        ge=0,
        le=1000,
        description="Smoothing eps of the cone model T(a) + sqrt(|p - a|^2 + eps^2) / s of the "
        "time-to-go, m (design choice).",
    )
    carrot_lookahead_m: float = Field(
        30.0,
        gt=0,
        le=10_000,
        description="Distance followed along -grad T from each warm-start point to the apex "
        "(carrot) of its cone model, m (design choice).",
    )
    max_iter: int = Field(
        40,
        ge=1,
        le=10_000,
        description="Iteration cap of one solve (the solver's max_iter), iterations (design choice).",
    )
    tol: float = Field(
        1.0e-3,
        gt=0,
        le=1,
        description="Convergence tolerance of the solver (its tol), 1 (design choice).",
    )
    mu_init: float = Field(
        1.0e-1,
        gt=0,
        le=1000,
        description="Initial barrier parameter of the interior-point solver (its mu_init), 1 "
        "(design choice).",
    )
    warm_start_duals: bool = Field(
        False,
        description="Start the solver from the previous solve's multipliers as well (design "
        "choice: off; it saved ~1 ms per solve but caused fallbacks).",
    )
    solver: MpcSolver = Field(
        "fatrop",
        description="NLP solver: 'fatrop' (structure-exploiting, bounded by max_iter) or 'ipopt' "
        "(MUMPS; the only one that honours solver_time_budget_s inside a solve) (design choice, "
        "measured: docs/planning.md).",
    )
    collision_model: CollisionModel = Field(
        "face",
        description="Collision model of the first solve: 'face' (one linear separating plane per "
        "point and box, its face chosen from the warm start) or 'lse' (smooth max of the face "
        "distances, lets the solver switch faces; slower) (design choice).",
    )
    warm_start: WarmStart = Field(
        "retimed",
        description="Primal guess of a solve: 'retimed' flies the warm start's path at its capped "
        "speeds, dynamically consistent from the measured state; 'consistent' re-integrates its "
        "velocities; 'consistent_guess_only' does so but keeps the faces of the warm start's "
        "positions; 'given' uses the warm start as it is (design choice, measured: docs/planning.md).",
    )
    compile_models: tuple[CollisionModel, ...] = Field(
        ("face",),
        description="Collision models whose NLP functions run as compiled C (cached on disk); the "
        "others, and all of them when no C compiler is found, run on CasADi's VM (design choice: "
        "the LSE model's C is too large to compile by default).",
    )
    soft_collision_weight: float = Field(
        0.0,
        ge=0,
        le=1e6,
        description="Exact L1 penalty W of one slack per stage shared by that stage's collision "
        "constraints in the first solve, s per m of violation; 0 = hard constraints (design choice: "
        "hard; soft_retry_weight sets the soft retry).",
    )
    terminal_hover: bool = Field(
        False,
        description="Terminal constraint v_N = 0: every plan ends at rest (design choice: off; on, "
        "it lengthened the case study's missions and slowed the solves).",
    )
    soft_retry_weight: float = Field(
        10.0,
        ge=0,
        le=1e6,
        description="L1 weight W of the soft-collision face model that retries a failed face solve "
        "before the LSE model, s/m; 0 = no soft retry; only with collision_model = 'face' "
        "(design choice, measured: docs/planning.md).",
    )
    lse_retry: bool = Field(
        True,
        description="Retry with the smooth-max (LSE) model last when the face solves fail; only "
        "with collision_model = 'face' (design choice).",
    )
    current_limit_horizon_s: float = Field(
        2.0,
        ge=0,
        le=1000,
        description="Span of the first stages whose speed limit is capped by the limit in force now "
        "(the UAV knows its own map-update rate), so that the plan is flown as planned instead of "
        "time-scaled, s (design choice).",
    )


class SafetyConfig(Section):
    """Obstacles for the MPC, the cautious and presumed-matter rules, and the stall watchdog."""

    cautious_radius_m: float = Field(
        40.0,
        ge=0,
        le=10_000,
        description="Radius round the UAV within which an observed cell counts up to its upper "
        "height bound (a wall whose top was never seen is not overflown), m; the rule stays on "
        "every cell the UAV has been this close to; beyond, the proven lower bounds count "
        "(design choice).",
    )
    presume_after_s: float = Field(
        4.0,
        gt=0,
        le=100_000,
        description="Time the UAV hovers, held back by unknown space, before the unobserved cells "
        "there are taken as matter until observed, s (design choice).",
    )
    presume_radius_m: float = Field(
        8.0,
        ge=0,
        le=10_000,
        description="Radius of the unobserved cells taken as matter round the point where the plan "
        "met unknown space, m (design choice).",
    )
    stall_window_s: float = Field(
        60.0,
        gt=0,
        le=1_000_000,
        description="The mission ends 'unreachable' after this long without progress (time-to-go "
        "1 s below its best) and without new ground, s (design choice).",
    )
    stall_ground_cell_m: float = Field(
        10.0,
        gt=0,
        le=10_000,
        description="Side of the ground squares whose first overflight counts as new ground and "
        "restarts the stall clock, m (design choice).",
    )
    box_window_m: float = Field(
        120.0,
        gt=0,
        le=100_000,
        description="Half-width of the square window round the UAV whose obstacle raster is cut "
        "into building boxes for the MPC's collision constraints, m (design choice).",
    )
    box_closing: bool = Field(
        True,
        description="Grey-close the obstacle raster (radius: the safety margin) before cutting it "
        "into boxes, so that a wall broken by gaps narrower than the margin is one box; the "
        "inflated raster the gate checks is unchanged (design choice).",
    )


class PlusConfig(Section):
    """The ``ecaaf-plus`` explorer strategies (:mod:`ecaaf.planning.explorer`): the objective's
    weight, the learned speed belief (:class:`ecaaf.offload.speed_belief.LearnedSpeedBelief`) and
    active perception (the camera's heading)."""

    nlos_weight: float | None = Field(
        None,
        ge=0,
        le=1000,
        description="Weight of the expected NLoS time against the expected flight time in the "
        "ecaaf-plus objective (MPC and time-to-go field), 1; unset = planning.nlos_weight (the "
        "paper's objective, Sec. IV-C: duration and NLoS time, weighted equally).",
    )
    predict_interference: bool = Field(
        True,
        description="Predict the downlink SINR of each link state against the expected interference "
        "of the other base stations (their sites are known, their rays' states from the probabilistic "
        "radio map), so the speed model sees the downlink losses near them; off: no downlink loss is "
        "predicted, as ECAAF (the paper, Sec. V-B).",
    )
    speed_altitude_edges_m: list[float] = Field(
        [22.5, 30.0, 40.0],
        min_length=1,
        max_length=50,
        description="Altitude band edges of the learned speed belief, m: 22.5 m is TR 36.777's switch "
        "from the terrestrial to the aerial path-loss model; above the 25 m BS two 10 m bands cover its "
        "array's side lobes (gains swing by 10 dB within 10 m there).",
    )
    speed_distance_edges_m: list[float] = Field(
        [50.0, 100.0, 200.0],
        min_length=1,
        max_length=50,
        description="Horizontal-distance band edges (to the serving BS) of the learned speed belief, m: "
        "doubling distances, one band per 6 dB of free-space loss.",
    )
    speed_state_strength_s: float = Field(
        10.0,
        gt=0,
        le=10_000,
        description="Prior strength of the offloading model's prediction in each link state's pooled "
        "slowness correction, s of observations: the link decorrelates over TR 38.901 UMa's shadow-"
        "fading correlation distance (37-50 m), 7-10 s of flight at 5 m/s, so the prior counts as one "
        "independent observation.",
    )
    speed_bin_strength_s: float = Field(
        10.0,
        gt=0,
        le=10_000,
        description="Prior strength of the state's pooled correction in each (altitude, distance) band, "
        "s of observations (the same reason as speed_state_strength_s).",
    )
    speed_current_radius_m: float = Field(
        5.0,
        gt=0,
        le=1000,
        description="Radius round the UAV within which the measured speed limit replaces the belief's, "
        "blended out to twice it, m: the radio map's vertical step, within which its prediction cannot "
        "resolve a change.",
    )
    perception_heading_step_deg: float = Field(
        10.0,
        gt=0,
        le=90,
        description="Spacing of the candidate camera headings round the velocity, deg: a twelfth of the "
        "120 deg field of view; a finer step moves the view by less than the region near its edge "
        "that the guard keeps free.",
    )
    perception_guard_deg: float = Field(
        10.0,
        ge=0,
        le=90,
        description="How far inside the horizontal field of view every point of the plan within "
        "braking reach must stay for a heading to be a candidate, deg: a depth ray near the edge of "
        "the view grazes the walls along the path and observes little of them (13 of 160 px).",
    )
    perception_route_stride_s: float = Field(
        2.0,
        gt=0,
        le=60,
        description="Plan time between the route points whose rays to the serving BS the camera may "
        "look at, s: 16 m at a typical 8 m/s, a third of a street block, closer rays cross nearly the "
        "same buildings; 6 rays over the 10 s horizon.",
    )
    perception_min_gain: float = Field(
        0.05,
        ge=0,
        le=100,
        description="Smallest gain in the expected information on the route's link states (sum over "
        "route points of P_LoS (1 - P_LoS) times the share of their ray's undecided cells in view) "
        "for which the camera turns away from the velocity, 1: a twentieth of one undecided route "
        "point, below which the gain is within the error of ignoring occlusion in the estimate.",
    )

    @model_validator(mode="after")
    def _check(self) -> PlusConfig:
        for name in ("speed_altitude_edges_m", "speed_distance_edges_m"):
            edges = getattr(self, name)
            if any(b <= a for a, b in itertools.pairwise(edges)) or not all(math.isfinite(e) for e in edges):
                raise ValueError(f"{name} must be finite and strictly increasing (got {edges})")
        return self


class PlanningConfig(Section):
    horizon_s: float = Field(
        10.0, gt=0, le=120, description="MPC planning horizon, s (paper Sec. V-A: 10 s)."
    )
    dt_s: float = Field(
        0.5, gt=0, le=10, description="MPC stage length, s (design choice: 0.5 s, N = 20 stages)."
    )
    replan_period_s: float = Field(
        0.5, gt=0, le=10, description="Replanning period, s (design choice: 0.5 s, at most 1 s)."
    )
    safety_margin_m: float = Field(
        3.0, ge=0, le=50, description="Obstacle inflation, m (assumed; covers v*dt/2 tunnelling)."
    )
    nlos_weight: float = Field(
        1.0, ge=0, le=1000, description="Weight of predicted NLoS time against flight time, 1."
    )
    field_solver: Literal["fmm", "skfmm"] = Field(
        "fmm",
        description="Eikonal solver of the time-to-go field: 'fmm' (compiled second-order fast marching) "
        "or 'skfmm' (scikit-fmm's travel_time, the reference; ~2x slower).",
    )
    solver_time_budget_s: float = Field(
        0.5, gt=0, le=60, description="Wall-clock budget of one MPC solve, s."
    )
    enforce_time_budget: bool = Field(
        False,
        description="Treat a solve over solver_time_budget_s as a failure (fallback). Off by default: wall time "
        "depends on the machine, and a simulated study must give the same result for the same seed.",
    )
    field: FieldConfig = Field(default_factory=FieldConfig)
    mpc: MpcConfig = Field(default_factory=MpcConfig)
    safety: SafetyConfig = Field(default_factory=SafetyConfig)
    plus: PlusConfig = Field(default_factory=PlusConfig)

    @model_validator(mode="after")
    def _check(self) -> PlanningConfig:
        if self.dt_s > self.horizon_s:
            raise ValueError(f"dt_s ({self.dt_s}) must not exceed horizon_s ({self.horizon_s})")
        return self

    @property
    def stages(self) -> int:
        """Number of MPC stages N = horizon / dt."""
        return max(1, round(self.horizon_s / self.dt_s))
