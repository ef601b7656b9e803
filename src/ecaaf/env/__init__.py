"""A Gymnasium environment on the mission loop: learned planners on the same cities, links and
safety rules as the paper's strategies (the ``[gym]`` extra).

``import ecaaf`` registers :data:`ENV_ID` (entry point :data:`ENTRY_POINT`) when gymnasium is
installed::

    import gymnasium as gym
    import ecaaf

    env = gym.make("ecaaf/CityFlight-v0")
    obs, info = env.reset(seed=0)  # campaign --seed 0, test 0

:class:`~ecaaf.env.city_flight.CityFlightEnv` (the environment),
:class:`~ecaaf.env.reward.RewardConfig` (its reward), :class:`~ecaaf.env.baselines.MpcPolicy`
(the paper's MPC strategies as velocity-command policies) and
:func:`~ecaaf.env.baselines.score_policy` (the campaign's metrics over episodes). The names
are imported on first use (gymnasium is imported only then).
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

#: The environment's Gymnasium id.
ENV_ID = "ecaaf/CityFlight-v0"
#: Its entry point, as Gymnasium's registry takes it.
ENTRY_POINT = "ecaaf.env.city_flight:CityFlightEnv"

if TYPE_CHECKING:
    from ecaaf.env.baselines import MpcPolicy, score_policy
    from ecaaf.env.city_flight import CityFlightEnv
    from ecaaf.env.reward import RewardConfig

_EXPORTS = {
    "CityFlightEnv": "ecaaf.env.city_flight",
    "RewardConfig": "ecaaf.env.reward",
    "MpcPolicy": "ecaaf.env.baselines",
    "score_policy": "ecaaf.env.baselines",
}


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'ecaaf.env' has no attribute {name!r}")
    return getattr(import_module(module), name)


__all__ = ["ENTRY_POINT", "ENV_ID", "CityFlightEnv", "MpcPolicy", "RewardConfig", "score_policy"]
