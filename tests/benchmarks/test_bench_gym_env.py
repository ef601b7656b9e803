"""The environment benchmark times the env step beside the mission's own step and reports the
targets it measured against."""

from __future__ import annotations

import pytest

from benchmarks.gym_env import FLOOR_STEPS_PER_S, STEPS, TARGET_STEPS_PER_S, bench_gym_env
from benchmarks.harness import available


def test_gym_env_benchmark_registered_and_reports_its_targets() -> None:
    assert "gym-env" in available()
    res = bench_gym_env(repeats=1)
    assert [c.name for c in res.cases] == ["reset", "env-step-random", "mission-step-no-planner"]
    notes = res.notes
    assert notes["env_steps_per_s"] > 0 and notes["reset_s"] > 0
    assert (
        notes["target_steps_per_s"] == TARGET_STEPS_PER_S and notes["floor_steps_per_s"] == FLOOR_STEPS_PER_S
    )
    assert notes["met_floor"] == (notes["env_steps_per_s"] >= FLOOR_STEPS_PER_S)
    # A ratio of two wall times: its value is the benchmark's to report, not a test's to bound
    # (one repeat on a loaded machine can time the mission step above the env step).
    by = {c.name: c for c in res.cases}
    env, mission = by["env-step-random"].extra, by["mission-step-no-planner"].extra
    share = 1.0 - env["steps_per_s"] / mission["steps_per_s"]  # 1 - mission time / env time
    assert notes["observation_share"] == pytest.approx(share) and share < 1.0
    # the step rates leave the resets inside a round out: never below the whole round's rate
    for extra, case in ((env, by["env-step-random"]), (mission, by["mission-step-no-planner"])):
        assert extra["steps_per_s_with_resets"] == STEPS / case.median_s
        assert extra["steps_per_s"] >= extra["steps_per_s_with_resets"]
    assert notes["env_steps_per_s"] == env["steps_per_s"]
