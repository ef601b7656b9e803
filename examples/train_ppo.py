"""Train PPO on ``ecaaf/CityFlight-v0`` for a few thousand steps, then score it beside the MPC
strategies (Baseline, ECAAF, GlobeMap) on the same missions with the campaign's metrics.

    pip install torch==2.13.0 && pip install -e '.[rl]'   # a CPU build of PyTorch first
    .venv/bin/python examples/train_ppo.py [--steps 4096] [--episodes 3] [--seed 0] [--quick]

The city is small (200 x 200 m, missions of 80-120 m, 40 s) so that a few thousand steps show
something; the defaults of the environment are the paper's 400 m city. The action is rescaled to
[-1, 1] (``RescaleAction``; the environment's own unit is m/s). PPO is Stable-Baselines3's with
its default hyperparameters: a few thousand steps teach it little, and the table says so — this
example shows the loop (train, then score with the campaign's metrics beside the MPC strategies
on the same missions), not a tuned agent. ``--quick`` trains 256 steps and scores one episode.
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from ecaaf.config import Scenario, scenario_from_dict
from ecaaf.env import CityFlightEnv, MpcPolicy, score_policy
from ecaaf.sim.metrics import MissionMetrics

#: Test indices trained on are never scored: evaluation flies campaign tests from this one on.
FIRST_EVAL_TEST = 1000


def small_city(seed: int) -> Scenario:
    return scenario_from_dict(
        {
            "seed": seed,
            "area": {"size_x_m": 200.0, "size_y_m": 200.0},
            "mission": {"start_dest_distance_m": 110.0, "time_limit_s": 40.0},
            "campaign": {"distance_min_m": 80.0, "distance_max_m": 120.0},
        }
    )


def row(name: str, ms: list[MissionMetrics]) -> str:
    arrived = sum(m.arrived for m in ms)
    return (
        f"{name:10s} {arrived:3d}/{len(ms):<3d} {np.mean([m.duration_s for m in ms]):9.1f} "
        f"{np.mean([m.distance_m for m in ms]):9.1f} {np.mean([m.mean_uplink_mbps for m in ms]):8.2f} "
        f"{np.mean([m.nlos_distance_ratio_pct for m in ms]):7.1f} {sum(m.collisions for m in ms):5d}"
    )


def main(argv: list[str] | None = None) -> list[str]:
    import gymnasium as gym
    from stable_baselines3 import PPO

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=4096, help="PPO training steps (default 4096)")
    parser.add_argument("--episodes", type=int, default=3, help="scored missions per policy (default 3)")
    parser.add_argument("--seed", type=int, default=0, help="campaign seed of the missions (default 0)")
    parser.add_argument("--quick", action="store_true", help="256 steps, one scored mission")
    args = parser.parse_args(argv)
    steps, episodes = (256, 1) if args.quick else (args.steps, args.episodes)
    scenario = small_city(args.seed)

    unit = (np.full(3, -1.0, dtype=np.float32), np.full(3, 1.0, dtype=np.float32))
    train_env = gym.wrappers.RescaleAction(CityFlightEnv(scenario), *unit)
    train_env.reset(seed=args.seed)
    n_steps = min(2048, max(64, steps // 2))
    model = PPO("MultiInputPolicy", train_env, n_steps=n_steps, batch_size=64, seed=args.seed, verbose=0)
    model.learn(total_timesteps=steps)

    def ppo_policy(obs: dict[str, Any]) -> np.ndarray:
        action, _ = model.predict(obs, deterministic=True)
        return np.asarray(action, dtype=np.float32)

    tests = range(FIRST_EVAL_TEST, FIRST_EVAL_TEST + episodes)
    lines = [f"{'policy':10s} arrived duration_s distance_m uplink_Mbps NLoS_% coll."]
    eval_env = gym.wrappers.RescaleAction(CityFlightEnv(scenario), *unit)
    lines.append(row("ppo", score_policy(eval_env, ppo_policy, tests, seed=args.seed)))
    for strategy in ("baseline", "ecaaf", "globemap"):
        env = CityFlightEnv(scenario, belief=strategy)
        lines.append(row(strategy, score_policy(env, MpcPolicy(env), tests, seed=args.seed)))
    lines.append(
        f"(PPO: {steps} training steps on tests 0..; scored on tests {tests.start}..{tests.stop - 1})"
    )
    for line in lines:
        print(line)
    return lines


if __name__ == "__main__":
    main()
