"""``ecaaf/CityFlight-v0``: Gymnasium's contract, seeding, the safety rules under arbitrary
commands, the reward against its formula, and the MPC strategies driven through the env."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import ecaaf
from ecaaf.config import Scenario, scenario_from_dict
from ecaaf.env import ENTRY_POINT, ENV_ID, CityFlightEnv, MpcPolicy, RewardConfig, score_policy
from ecaaf.env.reward import step_reward
from ecaaf.errors import InputError
from ecaaf.experiments.campaign import campaign_test_case
from ecaaf.sim.metrics import compute_metrics
from ecaaf.sim.mission import Mission, run_mission
from ecaaf.world.city import City


def small_scenario(time_limit_s: float = 40.0, seed: int = 3) -> Scenario:
    """A 200 m city with 80-120 m missions: the env's rules on missions of a few hundred steps."""
    return scenario_from_dict(
        {
            "seed": seed,
            "area": {"size_x_m": 200.0, "size_y_m": 200.0},
            "mission": {"start_dest_distance_m": 110.0, "time_limit_s": time_limit_s},
            "campaign": {"distance_min_m": 80.0, "distance_max_m": 120.0},
        }
    )


def test_registered_on_import_with_the_entry_point() -> None:
    assert ecaaf.GYM_ENV_ID == ENV_ID
    spec = gym.spec(ENV_ID)
    assert spec.entry_point == ENTRY_POINT


def test_passes_gymnasiums_env_checker() -> None:
    env = gym.make(ENV_ID, scenario=small_scenario(time_limit_s=5.0), render_mode="rgb_array").unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a warning of the checker is a defect too, except:
        # the action is a velocity in m/s, bounded by the UAV's limits (RescaleAction normalises it)
        warnings.filterwarnings("ignore", message=".*symmetric and normalized space")
        check_env(env, skip_render_check=False)


def test_reset_with_a_seed_is_reproducible_and_is_the_campaigns_test() -> None:
    s = small_scenario()
    env = CityFlightEnv(s)
    a, _ = env.reset(seed=11)
    first_city = env.city
    b, _ = env.reset(seed=11)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    np.testing.assert_array_equal(env.city.heights_m, first_city.heights_m)
    # episode 0 of seed 11 is campaign --seed 11's test 0; the next reset is its test 1
    _, _, start, goal = campaign_test_case(s.model_copy(update={"seed": 11}), 0)
    np.testing.assert_array_equal(env.mission.start_m, start)
    np.testing.assert_allclose(a["goal_m"], (goal - start).astype(np.float32))
    env.reset()
    _, city1, start1, _ = campaign_test_case(s.model_copy(update={"seed": 11}), 1)
    np.testing.assert_array_equal(env.mission.start_m, start1)
    np.testing.assert_array_equal(env.city.heights_m, city1.heights_m)
    # and the same actions give the same episode
    rewards = []
    for _ in range(2):
        env.reset(seed=5)
        rewards.append([env.step(np.array([3.0, -2.0, 0.5], dtype=np.float32))[1] for _ in range(30)])
    assert rewards[0] == rewards[1]


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_random_commands_never_break_the_safety_rules(seed: int) -> None:
    """Arbitrary commands: the speed never exceeds the limit in force (map-update rate, v_max),
    the altitude stays in its band, the UAV stays in the area, and any entry into a building is
    the episode's last step (``collision``)."""
    s = small_scenario(time_limit_s=20.0)
    env = CityFlightEnv(s)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    v_max, (z_lo, z_hi) = s.uav.max_speed_mps, (s.uav.min_altitude_m, s.uav.max_altitude_m)
    command = env.action_space.sample()
    while True:
        limit = env.sensed.decision.speed_limit_mps
        if rng.random() < 0.1:  # a new random command now and then, so that it is flown for a while
            command = rng.uniform(-v_max, v_max, 3).astype(np.float32)
        obs, _, terminated, truncated, info = env.step(command)
        m = env.mission
        assert np.linalg.norm(m.v) <= min(limit, v_max) + 1e-6
        assert z_lo - 1e-9 <= m.p[2] <= z_hi + 1e-9
        sx, sy = env.city.size_m
        assert 0.0 <= m.p[0] <= sx and 0.0 <= m.p[1] <= sy
        if terminated or truncated:
            assert info["end_reason"] in ("collision", "time_limit", "arrived")
            break
        assert bool(env.city.is_free(m.p))
        assert obs["speed_limit_mps"][0] == np.float32(env.sensed.decision.speed_limit_mps)


def _roof_city() -> tuple[Scenario, City, np.ndarray, np.ndarray]:
    """A 100 m city with one 30 m block in its middle and the start 4 m above its roof."""
    s = scenario_from_dict(
        {"seed": 0, "area": {"size_x_m": 100.0, "size_y_m": 100.0}, "mission": {"time_limit_s": 20.0}}
    )
    heights = np.zeros((100, 100))
    heights[40:60, 40:60] = 30.0
    base = ecaaf.build_city(s)
    city = City(1.0, heights, np.array([[40.0, 40.0, 60.0, 60.0, 30.0]]), base.stations)
    return s, city, np.array([50.0, 50.0, 34.0]), np.array([90.0, 90.0, 34.0])


def test_a_policy_that_descends_into_a_roof_is_terminated_with_the_collision_penalty() -> None:
    s, city, start, goal = _roof_city()
    env = CityFlightEnv(s, reward=RewardConfig(collision_penalty=123.0))
    env.reset(options={"city": city, "start_m": start, "destination_m": goal})
    total, steps = 0.0, 0
    while True:
        d0 = env.goal_distance_m
        nlos = not bool(env.sensed.link.los[env.mission.serving])
        _, reward, terminated, truncated, info = env.step(np.array([0.0, 0.0, -5.0], dtype=np.float32))
        steps += 1
        if terminated or truncated:
            break
        total += reward
    assert terminated and not truncated and info["end_reason"] == "collision"
    assert info["metrics"]["collisions"] >= 1 and not info["metrics"]["arrived"]
    w = s.planning.nlos_weight
    expected = -s.mission.dt_s * (1 + w * nlos) + (d0 - env.goal_distance_m) / s.uav.max_speed_mps - 123.0
    assert reward == pytest.approx(expected, abs=1e-12)
    assert steps < 30  # 4 m at up to 5 m/s^2: about a second


def test_the_default_collision_penalty_is_the_costliest_episode() -> None:
    s, city, start, goal = _roof_city()
    env = CityFlightEnv(s)
    env.reset(options={"city": city, "start_m": start, "destination_m": goal})
    while True:
        _, reward, terminated, truncated, _ = env.step(np.array([0.0, 0.0, -5.0], dtype=np.float32))
        if terminated or truncated:
            break
    assert reward < -(1 + s.planning.nlos_weight) * s.mission.time_limit_s + 1.0


def test_step_reward_by_hand() -> None:
    # 0.1 s in NLoS with w = 2 (0.3 s of cost), 1.5 m gained at v_max 15 m/s (0.1 s), no collision
    kw = dict(nlos_weight=2.0, progress_weight=1.0, collision_penalty=50.0, max_speed_mps=15.0)
    assert step_reward(0.1, True, 101.5, 100.0, False, **kw) == pytest.approx(-0.3 + 0.1)
    assert step_reward(0.1, False, 100.0, 100.0, True, **kw) == pytest.approx(-0.1 - 50.0)
    with pytest.raises(InputError, match="progress_weight"):
        RewardConfig(progress_weight=-1.0)


def test_progress_shaping_telescopes() -> None:
    """Over an episode the progress terms sum to (d_start - d_end) / v_max (potential-based)."""
    s = small_scenario(time_limit_s=6.0)
    env = CityFlightEnv(s, reward=RewardConfig(nlos_weight=0.0))
    obs, _ = env.reset(seed=4)
    d_start, total, steps = env.goal_distance_m, 0.0, 0
    while True:
        obs, reward, terminated, truncated, _ = env.step(
            obs["goal_m"] / max(1.0, np.linalg.norm(obs["goal_m"])) * 8
        )
        total += reward
        steps += 1
        if terminated or truncated:
            break
    expected = -steps * s.mission.dt_s + (d_start - env.goal_distance_m) / s.uav.max_speed_mps
    assert truncated and total == pytest.approx(expected, rel=1e-9)


def test_time_limit_truncates_with_the_campaigns_metrics() -> None:
    s = small_scenario(time_limit_s=2.0)
    env = CityFlightEnv(s)
    env.reset(seed=0)
    steps = 0
    while True:
        _, _, terminated, truncated, info = env.step(np.zeros(3, dtype=np.float32))
        steps += 1
        if terminated or truncated:
            break
    assert truncated and not terminated and steps == 20
    m = info["metrics"]
    assert m["end_reason"] == "time_limit" and m["duration_s"] == pytest.approx(2.0)
    assert m == compute_metrics(info["result"], env.city).to_dict()
    with pytest.raises(gym.error.ResetNeeded, match="reset"):
        env.step(np.zeros(3, dtype=np.float32))


def test_patches_show_the_explored_map_around_the_uav() -> None:
    env = CityFlightEnv(small_scenario(), map_patch_cells=9, map_patch_step_m=3.0)
    obs, _ = env.reset(seed=2)
    for _ in range(40):
        obs, *_ = env.step(np.array([4.0, 1.0, 0.0], dtype=np.float32))
    m = env.mission
    ex = m.explored
    ceiling = max(env.scenario.city.height_max_m, env.scenario.uav.max_altitude_m)
    for i in range(9):
        for j in range(9):
            x, y = m.p[0] + (i - 4) * 3.0, m.p[1] + (j - 4) * 3.0
            sx, sy = env.city.size_m
            if 0 <= x <= sx and 0 <= y <= sy:
                ix, iy = min(int(x // 1.0), ex.shape[0] - 1), min(int(y // 1.0), ex.shape[1] - 1)
                want = (min(ex.lower_m[ix, iy], ceiling), min(ex.upper_m[ix, iy], ceiling))
            else:
                want = (ceiling, ceiling)
            assert (obs["map_lower_m"][i, j], obs["map_upper_m"][i, j]) == pytest.approx(want, abs=1e-5)
    assert obs["map_lower_m"].max() > 0 or obs["map_upper_m"].min() < ceiling  # the camera mapped something


def test_bad_input_is_an_input_error() -> None:
    s = small_scenario()
    with pytest.raises(InputError, match="belief"):
        CityFlightEnv(s, belief="nope")
    with pytest.raises(InputError, match="map_patch_cells"):
        CityFlightEnv(s, map_patch_cells=0)
    env = CityFlightEnv(s)
    with pytest.raises(InputError, match="unknown key"):
        env.reset(options={"tset": 1})
    with pytest.raises(InputError, match="'test'"):
        env.reset(options={"test": -1})
    env.reset(seed=0)
    with pytest.raises(InputError, match="NaN"):
        env.step(np.array([np.nan, 0.0, 0.0], dtype=np.float32))


def test_render_draws_the_destination_and_the_uav() -> None:
    env = CityFlightEnv(small_scenario(), render_mode="rgb_array")
    env.reset(seed=1)
    for _ in range(10):
        env.step(np.array([5.0, 0.0, 0.0], dtype=np.float32))
    img = env.render()
    assert img is not None and img.dtype == np.uint8 and img.shape[2] == 3 and min(img.shape[:2]) >= 256
    assert np.any(np.all(img == (0, 170, 0), axis=-1)) and np.any(np.all(img == (220, 0, 0), axis=-1))
    assert CityFlightEnv(small_scenario()).render() is None


def test_the_vector_env_runs_two_copies() -> None:
    s = small_scenario(time_limit_s=3.0)
    # spawn: numba's OpenMP runtime must not be forked
    envs = gym.vector.AsyncVectorEnv([lambda: gym.make(ENV_ID, scenario=s)] * 2, context="spawn")
    try:
        obs, _ = envs.reset(seed=[7, 8])
        assert obs["goal_m"].shape == (2, 3)
        assert not np.array_equal(obs["goal_m"][0], obs["goal_m"][1])  # two seeds, two missions
        for _ in range(5):
            obs, rewards, _, _, _ = envs.step(envs.action_space.sample())
        assert rewards.shape == (2,) and np.all(np.isfinite(rewards))
    finally:
        envs.close()


@pytest.mark.parametrize("strategy", ["globemap", "baseline"])
def test_mpc_driven_through_the_env_flies_the_normal_mission(strategy: str) -> None:
    """The MPC strategies as velocity-command policies fly their missions as run_mission does:
    same end, duration within 10 % and path length within 10 % (the command discretisation and
    the env's stop rule, which ignores mapped buildings; docs/gym.md gives the measured gaps)."""
    s = small_scenario(time_limit_s=60.0)
    env = CityFlightEnv(s, belief=strategy)
    [via_env] = score_policy(env, MpcPolicy(env), [0], seed=2)
    derived, city, start, goal = campaign_test_case(s.model_copy(update={"seed": 2}), 0)
    direct = compute_metrics(run_mission(derived, city, start, goal, strategy), city)
    assert via_env.end_reason == direct.end_reason == "arrived"
    assert via_env.collisions == 0
    assert via_env.duration_s == pytest.approx(direct.duration_s, rel=0.10)
    assert via_env.distance_m == pytest.approx(direct.distance_m, rel=0.10)


@pytest.mark.parametrize(
    ("belief", "handover"),
    [
        ("ecaaf", "fixed"),
        ("baseline", "fixed"),
        ("globemap", "fixed"),
        ("ecaaf-plus", "fixed"),
        ("ecaaf", "a3"),
    ],
)
def test_cached_radio_patches_equal_a_fresh_computation(belief: str, handover: str) -> None:
    """The radio patches are recomputed only when the lattice cell, the altitude or the belief's
    version changes: at every step they equal the patches computed afresh (cache dropped)."""
    s = small_scenario()
    s = s.model_copy(update={"handover": s.handover.model_copy(update={"mode": handover})})
    env = CityFlightEnv(s, belief=belief)
    env.reset(seed=4)
    rng = np.random.default_rng(4)
    recomputed = 0
    for k in range(150):
        if k % 10 == 0:
            command = rng.uniform(-6.0, 6.0, 3).astype(np.float32)
        obs, _, terminated, truncated, _ = env.step(command)
        if terminated or truncated:
            break
        key = None if env._radio_cache is None else env._radio_cache[0]
        env._radio_cache = None
        nlos, speed = env._radio_patches()
        assert np.array_equal(obs["radio_nlos"], nlos) and np.array_equal(obs["radio_speed_mps"], speed)
        recomputed += int(key != env._radio_cache[0])
    assert k > 50 and recomputed == 0  # the fresh computation's key is the cached one's


def test_a_belief_without_a_version_gets_fresh_radio_patches_every_step() -> None:
    """A strategy that keeps no ``belief_version`` may learn from anything: its patches are
    never served from an earlier step's cache (here: a belief whose NLoS moves with time)."""

    class Drifting:
        def __init__(self, inner: object) -> None:
            self.inner, self.calls = inner, 0

        def __getattr__(self, name: str) -> object:
            if name == "belief_version":  # keeps none
                raise AttributeError(name)
            return getattr(self.inner, name)

        def predicted_nlos(self, xyz_m: np.ndarray) -> np.ndarray:
            self.calls += 1
            return np.full(np.shape(xyz_m)[:-1], (self.calls % 7) / 7.0)

    env = CityFlightEnv(small_scenario(), belief="baseline")
    env.reset(seed=4)
    env.mission.strategy = Drifting(env.mission.strategy)
    seen = set()
    for _ in range(20):
        obs, *_ = env.step(np.zeros(3, dtype=np.float32))  # hovering: same lattice cell and altitude
        seen.add(float(obs["radio_nlos"][0, 0]))
    assert len(seen) == 7 and env.mission.strategy.calls == 20


def test_radio_tables_across_resets_are_a_fresh_missions_and_never_another_citys() -> None:
    """The env keeps the radio maps' gain and bin tables across resets (a bank): each reset's
    map holds what a mission built on its own holds, and returning to a test gives its first
    observation again."""
    s = small_scenario()
    env = CityFlightEnv(s)
    first, _ = env.reset(seed=8, options={"test": 0})
    for test in (1, 2):
        env.reset(seed=8, options={"test": test})
        derived, city, start, goal = campaign_test_case(s.model_copy(update={"seed": 8}), test)
        alone = Mission(derived, city, start, goal, "ecaaf").strategy.radio_map.radio_map  # type: ignore[attr-defined]
        banked = env.mission.strategy.radio_map.radio_map  # type: ignore[union-attr]
        b = env.mission.serving  # type: ignore[union-attr]
        assert alone.active == banked.active == (b,)
        for name in ("gain_los_db", "gain_nlos_db", "capacity_los_bps", "capacity_nlos_bps", "bins"):
            np.testing.assert_array_equal(getattr(alone, name)[b], getattr(banked, name)[b], err_msg=name)
    assert env.link_tables.hits >= 2
    again, _ = env.reset(seed=8, options={"test": 0})
    for key in first:
        np.testing.assert_array_equal(first[key], again[key], err_msg=key)
