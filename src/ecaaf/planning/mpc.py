"""LoS-aware minimum-time MPC (paper Sec. IV-C), built once per mission with CasADi.

Decision variables: states ``x_k = (p_k, v_k)`` (k = 0..N) and accelerations ``a_k``
(k = 0..N-1), stage length ``dt``, horizon ``N dt`` (``PlanningConfig.horizon_s``).

    minimise   T_N(p_N) + (rho / N) sum_{k=1..N} T_k(p_k)              flight time: terminal
                                                                        time-to-go + stage progress
             + w_nlos sum_{k=1..N} dt f_k g_k(p_k) nlos_k(p_k)          predicted NLoS time
             + eps sum_k dt |a_k|^2                                     (regulariser)
    s.t.       p_{k+1} = p_k + v_k dt + a_k dt^2 / 2,  v_{k+1} = v_k + a_k dt    (exact double integrator)
               x_0 = measured state
               |a_k|^2 <= a_max^2,  |v_k|^2 <= vlim_k^2                 (speed limit of the belief)
               0 <= x_k <= Lx, 0 <= y_k <= Ly, z_min <= z_k <= z_max
               s_b(p) >= m_k - sigma_k  for the B nearest boxes b, at every p_k and every stage
                                         midpoint; sigma_k >= 0 (soft: + W sum sigma_k in the cost)

Local models (parameters, recomputed from the warm start at every solve, so the NLP is built
once and is pure SX: no grid lookup inside the solver):

- ``T_k(p) = T(a_k) + sqrt(|p - a_k|^2 + eps^2) / s_k``: a cone towards the "carrot" ``a_k``
  found by following ``-grad T`` for ``carrot_lookahead_m`` from the warm-start point
  (:meth:`TimeToGoField.carrots`); at the goal ``a_k`` is the goal. Convex and smooth. A first
  implementation used trilinear grid interpolants of ``T`` with parametric values: the kinks
  kept IPOPT at its 60-iteration cap (0.2-0.5 s per solve, measured in development).
- ``nlos_k(p) = n_k + g_k . d exp(-|d|^2 / (2 rho^2))``, ``d = p - pbar_k``: the belief's NLoS
  value and (central-difference) gradient at the warm-start point, its first-order effect
  bounded to a neighbourhood ``rho`` so that a linear model cannot reward running off.

Per-stage data computed by the caller from the warm start (see :mod:`ecaaf.planning.planner`):
``vlim_k`` = predicted speed limit at the warm-start position, floored by what braking allows
(``max(|v_0| - a_max k dt, 0)``, so a sudden drop never makes the NLP infeasible); ``f_k``
fades the NLoS weight near the goal: ``f_k = min(1, (1 + rho) T(pbar_k) / (w_nlos N dt))``. Without
it the UAV parks in LoS short of an NLoS goal (parking costs ``(1 + rho) T`` per solve, the transit
through the NLoS zone ``w_nlos`` per second). With it, wherever ``f_k < 1`` the effective weight
``w_nlos f_k = (1 + rho) T / (N dt)`` makes the NLoS cost of any transit of duration
``tau <= T <= N dt`` at most ``(1 + rho) T tau / (N dt) <= (1 + rho) T``: going never costs more
than parking, for any weight (tested with w_nlos = 3, where a 30 m distance fade still parked);
``m_k`` = safety margin + the distance a point can travel between checked samples.

Goal fade ``g_k(p) = T_k(p)^2 / (T_k(p)^2 + tau^2)`` (``MpcSettings.goal_nlos_fade_s`` = tau,
1 s; 0 = off): ~1 while the stage is seconds from the goal, ~0 at it, so that waiting at an
NLoS goal is free and arriving late only costs time (why: ``docs/planning.md``).

Soft collision constraints (``MpcSettings.soft_collision_weight`` W > 0; opt-in): one
slack ``sigma_k >= 0`` per stage (a fourth control, so every constraint stays in its stage, as
fatrop needs) relaxes its midpoint's and end point's clearances to ``s(p) >= m_k - sigma_k``;
the cost gains ``W sum sigma_k``, an exact L1 penalty (where the hard NLP is feasible and W
exceeds the multipliers the solution is the same; tested). The planner uses it as its first
retry after a failed face solve (``OnlinePlanner.soft_retry_weight``, W = 10 s/m); the safety
gate (exact, against the inflated raster) decides whether the least-violating plan is flown.

Regulariser: ``accel_weight`` 3e-2 (s per (m/s^2)^2 s): with the speed limit active at
every stage a near-zero weight left the accelerations almost free along the speed sphere.

Collision: a box ``(x0, y0, x1, y1, h)`` is cleared with margin ``m`` when the largest face
distance ``max(s)``, ``s = (x0 - x, x - x1, y0 - y, y - y1, z - h)``, is at least ``m`` (the
L-infinity inflation the safety check uses). Two models (``MpcSettings.collision_model``):

- ``"face"`` (default): per checked point and box, the face farthest from the warm-start point
  is fixed (a one-hot parameter) and ``s_face(p) >= m`` is imposed: a *linear* separating-plane
  constraint, sufficient for ``max(s) >= m``; the face is re-chosen at every replanning step.
- ``"lse"``: ``logsumexp(kappa s) / kappa - log(5) / kappa >= m``, a smooth lower bound of
  ``max(s)`` (conservative by at most ``log(5) / kappa``) that lets the solver switch faces.
  Its exact Hessian is ~150 k operations per evaluation (0.5 ms, most of a solve); the planner
  uses it only to retry when the face model fails (a fixed face can be infeasible near corners).

Solvers (``MpcSettings.solver``), exact Hessian; the variables and constraints are ordered
stage by stage, so fatrop's structure detection applies; IPOPT (MUMPS) is the alternative. The
face model's NLP functions run as compiled C cached on disk (:mod:`.mpc_backend`; the VM when no
compiler is available). The solver starts from a guess that flies the warm start's *path* at
the capped speeds (``MpcSettings.warm_start="retimed"``, :func:`.mpc_guess.retimed_warm_start`;
dynamically consistent, so the faces chosen from it are reachable). Only IPOPT honours
``solver_time_budget_s`` inside the solve (``max_wall_time``); fatrop is bounded by
``max_iter`` and the planner rejects a late solution. Every solution is returned with its
statistics; whether it may be flown is decided by the planner's exact raster check, never by
the solver's status alone (a solver may report an unconverged step that flies into a building).

Design history and measurements behind these choices (fatrop vs IPOPT, the compiled backend,
the guess, soft retries, the regulariser, the goal fade): ``docs/planning.md``."""

from __future__ import annotations

import math
import time
from typing import Any

import casadi as ca
import numpy as np

from ecaaf.planning.belief import FloatArray
from ecaaf.planning.mpc_backend import Backend, make_solver, solver_options
from ecaaf.planning.mpc_guess import (
    consistent_warm_start,
    face_selection,
    initial_slack,
    retimed_warm_start,
)
from ecaaf.planning.mpc_nlp import formulate
from ecaaf.planning.mpc_types import MpcSettings, MpcSolution, SolveStats, StageData

__all__ = ["FAR_BOX", "IPOPT_OK", "MpcProblem", "MpcSettings", "MpcSolution", "SolveStats", "StageData"]

#: IPOPT return statuses accepted as a converged solution.
IPOPT_OK = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
#: A box that never constrains (unused building slots).
FAR_BOX = (-1.0e4, -1.0e4, -0.9e4, -0.9e4, 1.0)


class MpcProblem:
    """The NLP above for fixed N, dt and bounds; :meth:`solve` runs one warm-started solve."""

    def __init__(
        self,
        stages: int,
        dt_s: float,
        area_m: tuple[float, float],
        altitude_m: tuple[float, float],
        max_speed_mps: float,
        max_accel_mps2: float,
        nlos_weight: float,
        time_budget_s: float,
        settings: MpcSettings = MpcSettings(),
    ) -> None:
        self.N, self.dt = int(stages), float(dt_s)
        self.settings, self.B = settings, settings.max_buildings
        self.max_speed, self.max_accel = float(max_speed_mps), float(max_accel_mps2)
        soft = settings.soft_collision_weight > 0
        self.soft, nu = soft, 4 if soft else 3
        # The formulation depends on these constants only: missions with the same ones (every
        # mission of a case study or of a campaign worker) share one expression graph, so the
        # graph (~0.25 s) and the solver's structure key are made once per process.
        self._nlp, lbg, ubg = formulate(
            self.N,
            self.dt,
            (float(area_m[0]), float(area_m[1])),
            (float(altitude_m[0]), float(altitude_m[1])),
            self.max_accel,
            float(nlos_weight),
            settings,
        )
        self.solver_name = settings.solver
        self._opts = solver_options(settings, time_budget_s)
        if settings.solver == "fatrop":
            self._opts["equality"] = [lo == hi for lo, hi in zip(lbg, ubg, strict=True)]
        # The solver is made at the first solve: the planner's LSE retry problem is often never
        # used in a mission, and building it (derivatives, structure detection) costs ~1 s.
        self._solver_fn: ca.Function | None = None
        self.backend: Backend | None = None
        self._lbg, self._ubg = np.array(lbg), np.array(ubg)
        # Variables: (x_k, u_k) interleaved; speed and acceleration boxes help IPOPT's scaling.
        stride = 6 + nu
        N = self.N
        self._idx_x = np.array([stride * k + np.arange(6) for k in range(N + 1)])
        self._idx_u = np.array([stride * k + 6 + np.arange(3) for k in range(N)])
        self._idx_s = np.array([stride * k + 9 for k in range(N)], dtype=np.intp) if soft else None
        n_w = stride * N + 6
        self._lbx, self._ubx = np.full(n_w, -np.inf), np.full(n_w, np.inf)
        if settings.solver == "ipopt":
            self._lbx[self._idx_u] = -max_accel_mps2
            self._ubx[self._idx_u] = max_accel_mps2
            self._lbx[self._idx_x[:, 3:]] = -max_speed_mps
            self._ubx[self._idx_x[:, 3:]] = max_speed_mps
        self._lam_x: FloatArray | None = None
        self._lam_g: FloatArray | None = None

    @property
    def _solver(self) -> ca.Function:
        return self.solver_function()

    def solver_function(self) -> ca.Function:
        """The nlpsol, made on first use (compiled or VM: :attr:`backend` says which)."""
        if self._solver_fn is None:
            compile_it = self.settings.collision_model in self.settings.compile_models
            name = f"ecaaf_mpc_{self.settings.collision_model}"
            self._solver_fn, self.backend = make_solver(
                name, self.settings, self._nlp, self._opts, compile_it
            )
        return self._solver_fn

    def _consistent_warm_start(
        self, x0: FloatArray, warm_v: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        return consistent_warm_start(x0, warm_v, self.dt, self.max_accel)

    def _face_selection(self, boxes: FloatArray, p: FloatArray, v: FloatArray, a: FloatArray) -> FloatArray:
        return face_selection(boxes, p, v, a, self.dt)

    def solve(
        self,
        data: StageData,
        warm_position_m: FloatArray,
        warm_velocity_mps: FloatArray,
        warm_accel_mps2: FloatArray,
    ) -> MpcSolution:
        """One solve from a warm start (states (N+1, 3) x2, accelerations (N, 3))."""
        N = self.N
        boxes = np.array(data.boxes, dtype=float).reshape(-1, 5)[: self.B]
        if boxes.shape[0] < self.B:
            boxes = np.vstack([boxes, np.tile(FAR_BOX, (self.B - boxes.shape[0], 1))])
        mode = self.settings.warm_start
        if mode == "given":  # MpcSettings has checked the mode
            init_p, init_v, init_a = warm_position_m, warm_velocity_mps, warm_accel_mps2
        elif mode == "retimed":
            init_p, init_v, init_a = retimed_warm_start(
                np.asarray(data.x0, float), warm_position_m, warm_velocity_mps, self.dt, self.max_accel
            )
        else:
            init_p, init_v, init_a = self._consistent_warm_start(
                np.asarray(data.x0, float), warm_velocity_mps
            )
        # The face rule (farthest face of each box from each checked point of the warm start) is
        # applied to the guess the solver starts from. Faces taken from the caller's positions
        # while the guess sits elsewhere left the guess violating its own constraints by metres:
        # most closed-loop solves then hit max_iter (measured: ``ecaaf bench planning-loop``).
        face_p, face_v, face_a = (
            (warm_position_m, warm_velocity_mps, warm_accel_mps2)
            if mode == "consistent_guess_only"
            else (init_p, init_v, init_a)
        )
        sel = self._face_selection(boxes, face_p, face_v, face_a)
        par = np.concatenate(
            [
                data.x0,
                data.speed_limit_mps,
                data.margin_m,
                data.nlos_fade,
                boxes.ravel(),
                sel.ravel(),
                data.carrot_m.ravel(),
                data.carrot_time_s,
                data.carrot_speed_mps,
                data.nlos_ref,
                data.nlos_grad_per_m.ravel(),
                data.nlos_at_m.ravel(),
            ]
        )
        w0 = np.empty(self._lbx.size)
        w0[self._idx_x] = np.hstack([init_p, init_v])
        w0[self._idx_u] = init_a
        w0[self._idx_x[0]] = data.x0
        if self._idx_s is not None:
            w0[self._idx_s] = initial_slack(
                boxes,
                sel if self.settings.collision_model == "face" else None,
                (init_p, init_v, init_a),
                np.asarray(data.margin_m, dtype=float),
                self.dt,
                self.settings.lse_sharpness_per_m,
            )
        w0 = np.clip(w0, self._lbx, self._ubx)
        args: dict[str, Any] = {
            "x0": w0,
            "p": par,
            "lbx": self._lbx,
            "ubx": self._ubx,
            "lbg": self._lbg,
            "ubg": self._ubg,
        }
        if self._lam_x is not None and self.settings.warm_start_duals:
            args["lam_x0"], args["lam_g0"] = self._lam_x, self._lam_g
        solver = self._solver
        t0 = time.perf_counter()
        try:
            out = solver(**args)
            st = solver.stats()
            status = str(st.get("return_status", "unknown"))
            # fatrop's iter_count (and its own iterations_count) stop counting when the
            # restoration phase starts; every iteration, restoration included, evaluates the
            # exact Hessian once, so that count is the honest one (IPOPT's includes it already).
            iters = int(st.get("iter_count", -1))
            if self.solver_name == "fatrop":
                iters = max(iters, int(st.get("n_call_nlp_hess_l", -1)))
            ok = status in IPOPT_OK if self.solver_name == "ipopt" else bool(st.get("success", False))
        except RuntimeError as err:  # CasADi raises on evaluation errors (NaN in the model...)
            out, status, iters, ok = None, f"exception: {err}".splitlines()[0], -1, False
        wall = time.perf_counter() - t0
        if out is None:
            nan = np.full((N + 1, 3), np.nan)
            stats = SolveStats(self.solver_name, status, False, iters, wall, math.nan)
            return MpcSolution(nan, nan.copy(), np.full((N, 3), np.nan), stats)
        w = np.asarray(out["x"]).ravel()
        ok = ok and bool(np.all(np.isfinite(w)))
        if ok:
            self._lam_x, self._lam_g = np.asarray(out["lam_x"]).ravel(), np.asarray(out["lam_g"]).ravel()
        else:
            self._lam_x = self._lam_g = None
        states, accel = w[self._idx_x], w[self._idx_u]
        slack = float(np.max(w[self._idx_s], initial=0.0)) if self._idx_s is not None else 0.0
        stats = SolveStats(self.solver_name, status, ok, iters, wall, float(out["f"]), slack)
        return MpcSolution(states[:, :3].copy(), states[:, 3:].copy(), accel, stats)
