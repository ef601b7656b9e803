"""The reward of ``ecaaf/CityFlight-v0``: the MPC strategies' own objective, shaped.

The paper's planners minimise flight time plus ``w`` times the time flown in NLoS of the serving
BS (``planning.nlos_weight``, paper Sec. IV-C). Per step of ``dt`` seconds the reward is

    r = -dt (1 + w nlos) + k (d_prev - d_now) / v_max  - c [collision]

with ``nlos`` the *true* link state of the step (the reward is the environment's judgement, not
the policy's belief), ``d`` the distance to the destination and ``k (d_prev - d_now) / v_max``
the potential-based shaping of Ng, Harada & Russell (ICML 1999) with potential ``-k d / v_max``:
it rewards progress densely without changing which policy is optimal (``k = 1``: one second of
reward per ``v_max`` metres gained, the least time the progress could have cost). A collision
ends the episode with the penalty ``c``; by default ``c = (1 + w) T_limit``, the most a whole
episode can cost in time and NLoS, so that crashing is never cheaper than flying on until the
time limit.
"""

from __future__ import annotations

from dataclasses import dataclass

from ecaaf.errors import InputError


@dataclass(frozen=True)
class RewardConfig:
    """Weights of the reward (see the module's docstring); ``None`` = the scenario's value."""

    #: NLoS weight ``w``; None = ``planning.nlos_weight`` (the MPC's objective).
    nlos_weight: float | None = None
    #: Shaping gain ``k`` of the progress term (0 = the unshaped objective).
    progress_weight: float = 1.0
    #: Collision penalty ``c``; None = ``(1 + w) * mission.time_limit_s``.
    collision_penalty: float | None = None

    def __post_init__(self) -> None:
        for name in ("nlos_weight", "progress_weight", "collision_penalty"):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or not v >= 0):
                raise InputError(f"reward.{name} must be a number >= 0, got {v!r}")


def step_reward(
    dt_s: float,
    nlos: bool,
    goal_distance_before_m: float,
    goal_distance_after_m: float,
    collided: bool,
    *,
    nlos_weight: float,
    progress_weight: float,
    collision_penalty: float,
    max_speed_mps: float,
) -> float:
    """One step's reward (the module's formula)."""
    r = -dt_s * (1.0 + nlos_weight * float(nlos))
    r += progress_weight * (goal_distance_before_m - goal_distance_after_m) / max_speed_mps
    if collided:
        r -= collision_penalty
    return r
