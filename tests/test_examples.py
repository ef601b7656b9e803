"""The examples run as they are (short missions here) and do what their docstrings say."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import numpy as np

from ecaaf import Mission, build_city, load_scenario, mission_endpoints
from ecaaf.planning.strategies import known_strategies

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _load(name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(f"example_{name}", EXAMPLES / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def test_custom_strategy_example_runs_and_its_strategy_ignores_csi() -> None:
    example = _load("custom_strategy")
    assert "ecaaf-no-csi" in known_strategies()
    lines = example.main(["--time-limit", "3"])
    assert [line.split()[0] for line in lines[1:]] == ["ecaaf", "ecaaf-no-csi"]
    # The registered strategy flies a mission by name; the BS's NLoS verdicts reach ECAAF's radio
    # map (sticky NLoS directions) but not the fourth strategy's.
    sc = load_scenario(seed=0)
    sc = sc.model_copy(update={"mission": sc.mission.model_copy(update={"time_limit_s": 4.0})})
    city = build_city(sc)
    start, goal = mission_endpoints(sc, city)
    sticky = {}
    for name in ("ecaaf", "ecaaf-no-csi"):
        m = Mission(sc, city, start, goal, name)
        m.run()
        sticky[name] = bool(np.any(m.strategy.radio_map.radio_map.sticky_nlos[m.serving]))
    assert sticky == {"ecaaf": True, "ecaaf-no-csi": False}


def test_train_ppo_example_trains_and_scores_beside_the_mpc_strategies() -> None:
    """The PPO example in its minute-long mode (needs the ``rl`` extra: PyTorch and
    Stable-Baselines3, which ``make test`` does not install; ``make test-rl`` does)."""
    import pytest

    pytest.importorskip("stable_baselines3", reason="the rl extra (PyTorch) is not installed")
    example = _load("train_ppo")
    lines = example.main(["--quick"])
    assert [line.split()[0] for line in lines[1:5]] == ["ppo", "baseline", "ecaaf", "globemap"]
    for line in lines[1:5]:
        arrived, total = line.split()[1].split("/")
        assert 0 <= int(arrived) <= int(total) == 1
    assert all(line.split()[1] == "1/1" for line in lines[2:5])  # the MPC strategies arrive
