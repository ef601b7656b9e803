"""``ecaaf/CityFlight-v0``: the mission loop as a Gymnasium environment.

One environment step is one mission step (``mission.dt_s``, 0.1 s by default) of
:class:`ecaaf.sim.mission.Mission`, with the policy's velocity command in place of the MPC's
plan: the truth, the offloading decision, the camera, the explored map and the serving BS's CSI
run as in every mission (:meth:`Mission.sense`), then the command is flown
(:meth:`Mission.act_velocity`) under the speed limit in force (the achievable map-update rate,
paper Sec. IV-B) and stop-before-unobserved space, fenced to the area and the altitude band.
Mapped buildings do not stop the UAV: flying into one is a collision.

Episodes are campaign tests: ``reset(seed=s)`` starts the stream of ``ecaaf campaign --seed s``,
episode ``i`` after it flies campaign test ``i`` (its city, start and destination), so a policy
and the MPC strategies (:mod:`ecaaf.env.baselines`) are scored on the same missions with the
campaign's metrics (``info["metrics"]`` at the episode's end). ``options={"test": i}`` picks a
test; ``options={"city": City, "start_m": ..., "destination_m": ...}`` flies a given mission.

Observation (``Dict``; metres, m/s, Mbit/s, dB): ``goal_m`` (destination minus position),
``altitude_m``, ``velocity_mps``, ``speed_limit_mps`` (in force), ``edge_mode`` (1 = frames
offloaded), ``uplink_mbps``, ``downlink_sinr_db``, ``csi`` (the serving BS's last LoS verdict:
0 none yet, 1 NLoS, 2 LoS), ``map_lower_m`` / ``map_upper_m`` (egocentric patches of the
explored map's height bounds, :mod:`ecaaf.env.patches`; beyond the area: the ceiling) and
``radio_nlos`` / ``radio_speed_mps`` (coarse patches around the UAV, at its altitude, of the
belief's predicted NLoS and speed limit: the radio map of the strategy named by ``belief``;
centred on the UAV's cell of the patch's lattice). Reward:
:mod:`ecaaf.env.reward`.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from ecaaf.config import Scenario, load_scenario
from ecaaf.env.patches import egocentric_patches, lattice_center_m, patch_offsets_m
from ecaaf.env.render import top_view_rgb
from ecaaf.env.reward import RewardConfig, step_reward
from ecaaf.errors import InputError
from ecaaf.experiments.campaign import campaign_test_case
from ecaaf.mapping.radiomap import LinkTableBank
from ecaaf.planning.strategies import known_strategies
from ecaaf.sim.metrics import compute_metrics
from ecaaf.sim.mission import CommandReport, Mission, Sensed
from ecaaf.world import City

FloatArray = NDArray[np.float64]
Observation = dict[str, Any]

#: Bounds of the link observations (beyond any cellular link; values are clipped to them).
MAX_RATE_MBPS = 10_000.0
MAX_ABS_SINR_DB = 300.0

#: How an episode ends: terminated (arrival, collision) or truncated (the time limit).
TERMINAL_REASONS = ("arrived", "collision", "left_area")


def _box(low: float, high: float, shape: tuple[int, ...]) -> spaces.Box:
    return spaces.Box(low=low, high=high, shape=shape, dtype=np.float32)


class CityFlightEnv(gymnasium.Env[Observation, NDArray[np.float32]]):
    """A UAV crossing a city it has never seen, commanded by velocity (module docstring).

    Args:
        scenario: the scenario (default: ``config`` or the built-in defaults, the paper's).
        config: a scenario TOML, when ``scenario`` is not given.
        belief: the strategy whose belief (explored map, radio map) the mission keeps and the
            observation shows: ``"ecaaf"`` (default, the paper's explored radio map),
            ``"baseline"``, ``"globemap"`` or a registered one.
        reward: the reward's weights (:class:`~ecaaf.env.reward.RewardConfig`).
        map_patch_cells, map_patch_step_m: the explored-map patches' size (cells per side) and
            pitch, m (default 32 x 2 m: 64 m around the UAV, beyond a 15 m/s UAV's 22.5 m braking
            distance at 5 m/s^2 both ways).
        radio_patch_cells, radio_patch_step_m: the radio patches' (default 16 x 8 m: 128 m).
        render_mode: ``None`` or ``"rgb_array"`` (the top view).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}  # noqa: RUF012 (gymnasium.Env's attribute)

    def __init__(
        self,
        scenario: Scenario | None = None,
        *,
        config: str | Path | None = None,
        belief: str = "ecaaf",
        reward: RewardConfig | None = None,
        map_patch_cells: int = 32,
        map_patch_step_m: float = 2.0,
        radio_patch_cells: int = 16,
        radio_patch_step_m: float = 8.0,
        render_mode: str | None = None,
    ) -> None:
        self.scenario = scenario if scenario is not None else load_scenario(config)
        if belief not in known_strategies():
            raise InputError(f"belief: unknown strategy {belief!r}; known: {', '.join(known_strategies())}")
        for name, n in (("map_patch_cells", map_patch_cells), ("radio_patch_cells", radio_patch_cells)):
            if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= 256:
                raise InputError(f"{name} must be an integer in [1, 256], got {n!r}")
        for name, step in (
            ("map_patch_step_m", map_patch_step_m),
            ("radio_patch_step_m", radio_patch_step_m),
        ):
            if isinstance(step, bool) or not isinstance(step, (int, float)) or not 0 < step <= 1000:
                raise InputError(f"{name} must be in (0, 1000] m, got {step!r}")
        if render_mode not in (None, "rgb_array"):
            raise InputError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.belief = belief
        self.reward_config = reward if reward is not None else RewardConfig()
        self.render_mode = render_mode
        self._map_n, self._map_step = map_patch_cells, float(map_patch_step_m)
        self._radio_n, self._radio_step = radio_patch_cells, float(radio_patch_step_m)
        self._radio_offsets_m = patch_offsets_m(radio_patch_cells, self._radio_step)

        s = self.scenario
        uav = s.uav
        size = max(s.area.size_x_m, s.area.size_y_m, uav.max_altitude_m)
        self._ceiling_m = float(max(s.city.height_max_m, uav.max_altitude_m))
        self.action_space = _box(-uav.max_speed_mps, uav.max_speed_mps, (3,))  # type: ignore[assignment]
        self.observation_space = spaces.Dict(
            {
                "goal_m": _box(-size, size, (3,)),
                "altitude_m": _box(0.0, uav.max_altitude_m, (1,)),
                "velocity_mps": _box(-uav.max_speed_mps, uav.max_speed_mps, (3,)),
                "speed_limit_mps": _box(0.0, uav.max_speed_mps, (1,)),
                "edge_mode": spaces.Discrete(2),
                "uplink_mbps": _box(0.0, MAX_RATE_MBPS, (1,)),
                "downlink_sinr_db": _box(-MAX_ABS_SINR_DB, MAX_ABS_SINR_DB, (1,)),
                "csi": spaces.Discrete(3),
                "map_lower_m": _box(0.0, self._ceiling_m, (map_patch_cells, map_patch_cells)),
                "map_upper_m": _box(0.0, self._ceiling_m, (map_patch_cells, map_patch_cells)),
                "radio_nlos": _box(0.0, 1.0, (radio_patch_cells, radio_patch_cells)),
                "radio_speed_mps": _box(0.0, uav.max_speed_mps, (radio_patch_cells, radio_patch_cells)),
            }
        )
        self._root_seed = int(s.seed)
        self._episode = -1
        self.mission: Mission | None = None
        self.city: City | None = None
        self.sensed: Sensed | None = None
        self.last_report: CommandReport | None = None
        self._path: list[FloatArray] = []
        self._radio_cache: tuple[tuple[Any, ...], NDArray[np.float32], NDArray[np.float32]] | None = None
        # The radio maps' gain and direction-bin tables across resets: every city's BSs are cut
        # out of a few tables over offsets (the same bits; ~70 ms per reset otherwise).
        self.link_tables = LinkTableBank()

    # -- gymnasium API --------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Observation, dict[str, Any]]:
        super().reset(seed=seed)
        opts = dict(options or {})
        unknown = set(opts) - {"test", "city", "start_m", "destination_m"}
        if unknown:
            raise InputError(
                f"reset options: unknown key {sorted(unknown)[0]!r}; known: test, city, start_m, destination_m"
            )
        if seed is not None:
            self._root_seed, self._episode = int(seed), 0
        else:
            self._episode += 1
        if "city" in opts:
            if "start_m" not in opts or "destination_m" not in opts:
                raise InputError("reset options: 'city' needs 'start_m' and 'destination_m'")
            scenario, city = self.scenario, opts["city"]
            start = np.asarray(opts["start_m"], dtype=np.float64)
            goal = np.asarray(opts["destination_m"], dtype=np.float64)
        else:
            test = opts.get("test", self._episode)
            if isinstance(test, bool) or not isinstance(test, (int, np.integer)) or test < 0:
                raise InputError(f"reset options: 'test' must be an integer >= 0, got {test!r}")
            base = self.scenario.model_copy(update={"seed": self._root_seed})
            scenario, city, start, goal = campaign_test_case(base, int(test))
        self.city = city
        self.mission = Mission(scenario, city, start, goal, self.belief, link_tables=self.link_tables)
        self.sensed = self.mission.sense()
        self.last_report = None
        self._radio_cache = None
        self._path = [self.mission.p.copy()]
        return self._observation(), self._info(None)

    def step(self, action: NDArray[np.float32]) -> tuple[Observation, float, bool, bool, dict[str, Any]]:
        m, sensed = self.mission, self.sensed
        if m is None or sensed is None:
            raise gymnasium.error.ResetNeeded("call reset() before step()")
        rc = self.reward_config
        s = m.scenario
        w = s.planning.nlos_weight if rc.nlos_weight is None else rc.nlos_weight
        penalty = (1.0 + w) * s.mission.time_limit_s if rc.collision_penalty is None else rc.collision_penalty
        before_m = float(np.linalg.norm(m.goal_m - m.p))
        nlos = not bool(sensed.link.los[m.serving])
        reason, self.last_report = m.act_velocity(sensed, np.asarray(action, dtype=np.float64))
        self._path.append(m.p.copy())
        after_m = float(np.linalg.norm(m.goal_m - m.p))
        reward = step_reward(
            s.mission.dt_s,
            nlos,
            before_m,
            after_m,
            reason in ("collision", "left_area"),
            nlos_weight=w,
            progress_weight=rc.progress_weight,
            collision_penalty=penalty,
            max_speed_mps=s.uav.max_speed_mps,
        )
        if reason is None:
            self.sensed = m.sense()
            obs = self._observation()
        else:
            obs = self._observation()  # the end state, with the last step's link
            self.sensed = None
        info = self._info(reason)
        info["nlos"] = nlos
        return obs, reward, reason in TERMINAL_REASONS, reason == "time_limit", info

    def render(self) -> NDArray[np.uint8] | None:
        if self.render_mode != "rgb_array" or self.mission is None or self.city is None:
            return None
        m = self.mission
        return top_view_rgb(
            m.explored,
            np.asarray(self._path),
            m.goal_m,
            np.stack([b.position_m for b in self.city.stations]),
            m.serving,
            ceiling_m=self._ceiling_m,
        )

    # -- observation and info -------------------------------------------------------------------
    def _observation(self) -> Observation:
        m = self.mission
        assert m is not None
        sensed = self.sensed
        link = sensed.link if sensed is not None else None
        decision = sensed.decision if sensed is not None else None
        p = m.p
        ex = m.explored
        ceiling = self._ceiling_m
        lower, upper = egocentric_patches(
            (ex.lower_m, ex.upper_m), ex.cell_m, p[:2], self._map_n, self._map_step, ceiling
        )
        nlos, speed = self._radio_patches()
        v_max = m.scenario.uav.max_speed_mps
        csi = 0 if m.last_csi_los is None else (2 if m.last_csi_los else 1)
        return {
            "goal_m": (m.goal_m - p).astype(np.float32),
            "altitude_m": np.array([p[2]], dtype=np.float32),
            "velocity_mps": np.clip(m.v, -v_max, v_max).astype(np.float32),
            "speed_limit_mps": np.array(
                [0.0 if decision is None else decision.speed_limit_mps], dtype=np.float32
            ),
            "edge_mode": int(decision is not None and decision.mode == "edge"),
            "uplink_mbps": np.array(
                [0.0 if link is None else min(link.uplink_bps / 1e6, MAX_RATE_MBPS)], dtype=np.float32
            ),
            "downlink_sinr_db": np.array(
                [0.0 if link is None else np.clip(link.downlink_sinr_db, -MAX_ABS_SINR_DB, MAX_ABS_SINR_DB)],
                dtype=np.float32,
            ),
            "csi": csi,
            "map_lower_m": np.minimum(lower, ceiling),
            "map_upper_m": np.minimum(upper, ceiling),
            "radio_nlos": nlos,
            "radio_speed_mps": speed,
        }

    def _radio_patches(self) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """The belief's predicted NLoS and speed limit on the coarse patch at the UAV's altitude
        (rounded to 1 m), recomputed when the lattice cell, that altitude or the strategy's
        ``belief_version`` change; a strategy that keeps no version may learn from anything
        (the link at every step, say): its patches are recomputed at every step."""
        m = self.mission
        assert m is not None
        p = m.p
        center = lattice_center_m(p[:2], self._radio_step)
        z = float(np.round(p[2]))
        belief = getattr(m.strategy, "belief_version", None)
        version = ("untracked", m.t_s) if belief is None else belief
        key = (float(center[0]), float(center[1]), z, version)
        if self._radio_cache is not None and self._radio_cache[0] == key:
            return self._radio_cache[1].copy(), self._radio_cache[2].copy()  # observations own their data
        n = self._radio_n
        # the patch's samples in row-major (i, j) order: x of row i, y of column j
        x = float(center[0]) + self._radio_offsets_m
        y = float(center[1]) + self._radio_offsets_m
        sx, sy = m.city.size_m
        inside = np.repeat((x >= 0) & (x <= sx), n) & np.tile((y >= 0) & (y <= sy), n)
        xyz = np.empty((n * n, 3))
        xyz[:, 0] = np.repeat(x, n)
        xyz[:, 1] = np.tile(y, n)
        xyz[:, 2] = z
        if not inside.all():
            xyz = xyz[inside]
        nlos = np.ones(n * n)
        speed = np.zeros(n * n)
        if xyz.shape[0]:
            nlos[inside] = np.asarray(m.strategy.predicted_nlos(xyz), dtype=np.float64).ravel()
            speed[inside] = np.asarray(m.strategy.predicted_speed_limit_mps(xyz), dtype=np.float64).ravel()
        shape = (self._radio_n, self._radio_n)
        v_max = m.scenario.uav.max_speed_mps
        out = (
            np.clip(nlos, 0.0, 1.0).reshape(shape).astype(np.float32),
            np.clip(speed, 0.0, v_max).reshape(shape).astype(np.float32),
        )
        self._radio_cache = (key, out[0].copy(), out[1].copy())
        return out

    def _info(self, reason: str | None) -> dict[str, Any]:
        m = self.mission
        assert m is not None
        info: dict[str, Any] = {"t_s": m.t_s, "test_seed": m.scenario.seed}
        rep = self.last_report
        if rep is not None:
            info.update(
                speed_limit_mps=rep.speed_limit_mps,
                unobserved_cap_mps=rep.unobserved_cap_mps,
                fenced_command_mps=rep.fenced_mps,
                geofence_held=rep.geofence_held,
            )
        if reason is not None:
            result = m.finish(reason)
            info["end_reason"] = reason
            info["metrics"] = compute_metrics(result, m.city).to_dict()
            info["result"] = result
        return info

    @property
    def goal_distance_m(self) -> float:
        """The UAV's distance to its destination, m (NaN before the first reset)."""
        m = self.mission
        return math.nan if m is None else float(np.linalg.norm(m.goal_m - m.p))
