"""Gymnasium environment benchmark: ``ecaaf/CityFlight-v0`` steps per second with a random
policy on the default 400 m city (observation patches included), and ``reset``.

Issue 22's targets: >= 1,000 env steps/s (>= 300 at the least) and ``reset`` <= 0.5 s. Beside
them, in the same run, the mission's own step without its planner (:meth:`Mission.sense` and
:meth:`Mission.act_velocity`, no observation) -- the floor the environment adds its observation
to -- so the observation's share is measured, not guessed.

A round that ends an episode (a random policy collides) resets the environment inside it; the
step rates leave that reset's time out (``reset`` is timed, and has its target, on its own) and
report the rounds' whole time beside them (``*_with_resets``): one reset costs ~150 steps.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from benchmarks.harness import BenchResult, compare, register

#: Steps per timed round (one episode's worth at most; a reset between rounds is not timed).
STEPS = 300
TARGET_STEPS_PER_S = 1000.0
FLOOR_STEPS_PER_S = 300.0
TARGET_RESET_S = 0.5


@register("gym-env", "ecaaf/CityFlight-v0: env steps/s with a random policy, reset time")
def bench_gym_env(repeats: int) -> BenchResult:
    from ecaaf.env import CityFlightEnv

    env = CityFlightEnv()
    rng = np.random.default_rng(0)
    v_max = env.scenario.uav.max_speed_mps
    # one random command held for a second at a time (a fresh one every step only jitters in place)
    commands = np.repeat(rng.uniform(-v_max, v_max, (STEPS // 10 + 1, 3)), 10, axis=0)[:STEPS]
    episode = {"seed": 0}
    #: Per round of each step case: its time without the resets inside it, and their number.
    step_only_s: dict[str, list[float]] = {"env-step-random": [], "mission-step-no-planner": []}
    resets: dict[str, list[int]] = {"env-step-random": [], "mission-step-no-planner": []}

    def fresh() -> None:
        episode["seed"] += 1
        env.reset(seed=episode["seed"])

    def run(step: Any, case: str) -> None:
        t0, reset_s, n = time.perf_counter(), 0.0, 0
        for k in range(STEPS):
            if step(commands[k]):
                r0 = time.perf_counter()
                fresh()
                reset_s += time.perf_counter() - r0
                n += 1
        step_only_s[case].append(time.perf_counter() - t0 - reset_s)
        resets[case].append(n)

    def env_steps() -> None:
        def one(c: np.ndarray) -> bool:
            _, _, terminated, truncated, _ = env.step(c.astype(np.float32))
            return bool(terminated or truncated)

        run(one, "env-step-random")

    def mission_steps() -> None:
        def one(c: np.ndarray) -> bool:
            m = env.mission
            assert m is not None and env.sensed is not None
            reason, _ = m.act_velocity(env.sensed, c)
            if reason is None:
                env.sensed = m.sense()
            return reason is not None

        run(one, "mission-step-no-planner")

    fresh()
    cases = compare(
        {"reset": fresh, "env-step-random": env_steps, "mission-step-no-planner": mission_steps},
        repeats=repeats,
    )
    by = {c.name: c for c in cases}
    step_median_s = {}
    for name in ("env-step-random", "mission-step-no-planner"):
        timed = step_only_s[name][-repeats:]  # the rounds the harness timed (after its warm-up)
        step_median_s[name] = float(np.median(timed))
        by[name].extra["steps_per_s"] = STEPS / step_median_s[name]
        by[name].extra["us_per_step"] = 1e6 * step_median_s[name] / STEPS
        by[name].extra["steps_per_s_with_resets"] = STEPS / by[name].median_s
        by[name].extra["resets_in_rounds"] = int(sum(resets[name][-repeats:]))
    rate = by["env-step-random"].extra["steps_per_s"]
    return BenchResult(
        "gym-env",
        f"CityFlight-v0 on the default city, {STEPS} steps per round",
        cases,
        {
            "env_steps_per_s": rate,
            "env_steps_per_s_with_resets": by["env-step-random"].extra["steps_per_s_with_resets"],
            "reset_s": by["reset"].median_s,
            "observation_share": 1.0
            - step_median_s["mission-step-no-planner"] / step_median_s["env-step-random"],
            "target_steps_per_s": TARGET_STEPS_PER_S,
            "floor_steps_per_s": FLOOR_STEPS_PER_S,
            "target_reset_s": TARGET_RESET_S,
            "met_target": rate >= TARGET_STEPS_PER_S and by["reset"].median_s <= TARGET_RESET_S,
            "met_floor": rate >= FLOOR_STEPS_PER_S,
        },
    )
