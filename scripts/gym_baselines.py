"""Score the MPC strategies through ``ecaaf/CityFlight-v0`` beside their normal missions, and
two scripted policies, on the same campaign tests (the table of docs/gym.md).

    .venv/bin/python scripts/gym_baselines.py [--tests 5] [--seed 0] [--config FILE]

For each of Baseline / ECAAF / GlobeMap: the campaign's metrics of ``run_mission`` (as
``ecaaf campaign`` flies it) and of the same strategy as a velocity-command policy in the
environment (:class:`ecaaf.env.MpcPolicy`), with the per-test gap in duration; then a
goal-seeking policy (straight at the destination at the speed limit in force, the environment's
safety rules doing the rest) and a random one (a uniform random velocity held for a second).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any

import numpy as np

from ecaaf.config import load_scenario
from ecaaf.env import CityFlightEnv, MpcPolicy, score_policy
from ecaaf.experiments.campaign import campaign_test_case
from ecaaf.sim.metrics import MissionMetrics, compute_metrics
from ecaaf.sim.mission import run_mission


def summary(name: str, ms: list[MissionMetrics], gap: str = "") -> str:
    return (
        f"| {name} | {sum(m.arrived for m in ms)}/{len(ms)} | {np.mean([m.duration_s for m in ms]):.1f} | "
        f"{np.mean([m.distance_m for m in ms]):.1f} | {np.mean([m.mean_uplink_mbps for m in ms]):.2f} | "
        f"{np.mean([m.nlos_distance_ratio_pct for m in ms]):.1f} | {sum(m.collisions for m in ms)} | {gap} |"
    )


def goal_seeking(env: CityFlightEnv) -> Callable[[dict[str, Any]], np.ndarray]:
    def policy(obs: dict[str, Any]) -> np.ndarray:
        g = np.asarray(obs["goal_m"], dtype=np.float64)
        n = float(np.linalg.norm(g))
        speed = min(float(obs["speed_limit_mps"][0]), n / 1.0)  # slow down over the last metres
        return (g / max(n, 1e-9) * speed).astype(np.float32)

    return policy


def random_policy(env: CityFlightEnv, seed: int) -> Callable[[dict[str, Any]], np.ndarray]:
    rng = np.random.default_rng(seed)
    v_max = env.scenario.uav.max_speed_mps
    state = {"k": 0, "cmd": np.zeros(3, dtype=np.float32)}

    def policy(obs: dict[str, Any]) -> np.ndarray:
        if state["k"] % 10 == 0:
            state["cmd"] = rng.uniform(-v_max, v_max, 3).astype(np.float32)
        state["k"] += 1
        return state["cmd"]

    return policy


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tests", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--config", default=None)
    args = parser.parse_args(argv)
    scenario = load_scenario(args.config)
    base = scenario.model_copy(update={"seed": args.seed})
    tests = list(range(args.tests))
    print(
        "| policy | arrived | duration s | distance m | uplink Mbit/s | NLoS % | collisions | duration gap env - mission, s (median, max abs) |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for strategy in ("baseline", "ecaaf", "globemap"):
        direct = []
        for t in tests:
            derived, city, start, goal = campaign_test_case(base, t)
            direct.append(compute_metrics(run_mission(derived, city, start, goal, strategy), city))
        env = CityFlightEnv(scenario, belief=strategy)
        via = score_policy(env, MpcPolicy(env), tests, seed=args.seed)
        gaps = np.array([v.duration_s - d.duration_s for v, d in zip(via, direct, strict=True)])
        print(summary(f"{strategy} (mission)", direct), flush=True)
        print(
            summary(
                f"{strategy} (env, MpcPolicy)", via, f"{np.median(gaps):+.1f}, {np.max(np.abs(gaps)):.1f}"
            ),
            flush=True,
        )
    env = CityFlightEnv(scenario)
    print(
        summary("goal-seeking (env)", score_policy(env, goal_seeking(env), tests, seed=args.seed)), flush=True
    )
    env = CityFlightEnv(scenario)
    print(
        summary("random (env)", score_policy(env, random_policy(env, args.seed), tests, seed=args.seed)),
        flush=True,
    )


if __name__ == "__main__":
    main()
