"""The paper's MPC strategies as policies of ``ecaaf/CityFlight-v0``, and the campaign's
metrics over episodes, so that a learned policy and Baseline / ECAAF / GlobeMap are scored on the
same missions by the same numbers.

:class:`MpcPolicy` replans with the mission's own :class:`~ecaaf.planning.planner.OnlinePlanner`
on the environment's belief (make the environment with ``belief=`` the strategy to drive) at the
mission's replanning steps, exactly as :meth:`ecaaf.sim.mission.Mission.step` does, and commands
the plan's velocity at the end of each step. The environment then flies that command
(:meth:`~ecaaf.sim.mission.Mission.act_velocity`): within a plan stage the acceleration it needs
is the plan's own (at most ``uav.max_accel_mps2``), so the command reproduces the plan where no
limit binds; where the speed limit or stop-before-unobserved slows the UAV, the mission slows
down *along* the plan (plan time advances by ``sigma dt``) and so does this policy, from the
limit it is told. Two differences remain, both documented in ``docs/gym.md`` with their measured
effect: the environment's stop-before-unobserved ignores mapped buildings (the MPC's plans avoid
them), and a plan that ends the mission (``unreachable``, ``stalled``) makes the policy hover
until the time limit (the environment has no such ending).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ecaaf.env.city_flight import CityFlightEnv
from ecaaf.planning.trajectory import Plan
from ecaaf.sim import flight
from ecaaf.sim.metrics import MissionMetrics

Policy = Callable[[dict[str, Any]], NDArray[np.float32]]


class MpcPolicy:
    """The environment's belief's MPC as a velocity-command policy (module docstring).

    Call :meth:`reset` after each ``env.reset``; ``policy(obs)`` returns the command.
    """

    def __init__(self, env: Any) -> None:
        self.env: CityFlightEnv = env.unwrapped
        self.plan: Plan | None = None
        self.ended_reason = ""  # why the planner would have ended the mission ("" if it did not)
        self._tau_s = 0.0

    def reset(self) -> None:
        """Start an episode: the planner's pre-flight field solve, as :meth:`Mission.run` does."""
        m = self.env.mission
        if m is None:
            raise RuntimeError("reset the environment before the policy")
        m.prepare_s = m.planner.prepare(m.strategy, m.p)
        self.plan, self.ended_reason, self._tau_s = None, "", 0.0

    def __call__(self, observation: dict[str, Any]) -> NDArray[np.float32]:
        m, sensed = self.env.mission, self.env.sensed
        if m is None or sensed is None:
            raise RuntimeError("the environment's episode has ended: reset it")
        dt = m.scenario.mission.dt_s
        if sensed.replan_due and not self.ended_reason:
            plan = m.planner.replan(
                m.strategy, m.p, m.v, m.t_s, sensed.decision.speed_limit_mps, solver_fault=sensed.solver_fault
            )
            if plan.ends_mission:
                self.ended_reason, self.plan = (
                    plan.reason or ("stalled" if plan.stalled else "unreachable"),
                    None,
                )
            else:
                self.plan, self._tau_s = plan, 0.0
        if self.plan is None:
            return np.zeros(3, dtype=np.float32)
        p = self.plan
        _, v_now = flight.plan_state(p.position_m, p.velocity_mps, p.accel_mps2, p.dt_s, self._tau_s)
        speed = math.sqrt(float(v_now.dot(v_now)))
        limit = min(sensed.decision.speed_limit_mps, m.scenario.uav.max_speed_mps)
        report = self.env.last_report
        if report is not None:  # last step's stop-before-unobserved cap (the mission's own is per step)
            limit = min(limit, report.unobserved_cap_mps)
        sigma = 1.0 if speed <= limit else limit / speed
        self._tau_s += sigma * dt
        _, v_next = flight.plan_state(p.position_m, p.velocity_mps, p.accel_mps2, p.dt_s, self._tau_s)
        return np.asarray(v_next, dtype=np.float32)


def score_policy(
    env: Any,
    policy: Policy | MpcPolicy,
    episodes: int | Iterable[int],
    *,
    seed: int | None = None,
) -> list[MissionMetrics]:
    """The campaign's :class:`~ecaaf.sim.metrics.MissionMetrics` of ``policy`` over episodes.

    Args:
        env: a ``CityFlight-v0`` environment (wrapped or not).
        policy: ``obs -> action`` (an :class:`MpcPolicy` is reset at each episode's start).
        episodes: a count (campaign tests 0, 1, ...) or the test indices to fly.
        seed: the campaign seed (default: the environment's scenario seed).

    Returns:
        One :class:`MissionMetrics` per episode, as ``ecaaf campaign --seed seed`` records them
        for its tests (``wall_s`` unset).
    """
    base: CityFlightEnv = env.unwrapped
    root = base.scenario.seed if seed is None else seed
    tests = range(episodes) if isinstance(episodes, int) else list(episodes)
    out: list[MissionMetrics] = []
    for k, test in enumerate(tests):
        obs, _ = env.reset(seed=root if k == 0 else None, options={"test": int(test)})
        if isinstance(policy, MpcPolicy):
            policy.reset()
        while True:
            obs, _, terminated, truncated, info = env.step(policy(obs))
            if terminated or truncated:
                out.append(MissionMetrics.from_dict(info["metrics"]))
                break
    return out
