"""``ecaaf-plus``: an explorer that plans on what it knows and on what the city's statistics say.

The belief (paper Sec. IV-C, with the uncertainty the paper leaves out):

- **obstacles**: its own explored map, as ECAAF (proven lower bounds; the cautious raster near
  the UAV; unknown space free for the field, never entered by the gate);
- **link**: the probabilistic radio map of the serving BS (:mod:`ecaaf.mapping.plosmap`): the
  probability ``P`` that no building blocks the ray, from the explored map's proven bounds and,
  for what it does not prove, the city's stated statistics (Rayleigh heights per lot of the
  known street grid), folded with the serving BS's CSI verdicts:

  - an NLoS verdict at the UAV (distance ``d`` from the BS, BS-centred direction bin ``beta``,
    the exact radio map's bins): every point of bin ``beta`` at ``d`` or farther is NLoS, sticky
    (the blocker lies between the BS and the UAV, so it blocks the ray beyond as well);
  - a LoS verdict: every point of ``beta`` at ``d`` or nearer is LoS (the ray to the UAV is clear,
    so is the part of it nearer the BS);

  a verdict where the map proves the opposite at the UAV is ignored (the map's proof is
  certain, a verdict is wrong with the CSI test's error rates), and points the map proves keep
  their state;
- **speed**: the speed that gives the expected time, ``1 / E[1/v]``, ``E[1/v] = P w_LoS +
  (1 - P) w_NLoS`` with each state's slowness learnt online from the speed limits the UAV got
  (:class:`ecaaf.offload.speed_belief.LearnedSpeedBelief`, seeded with the offloading model's
  prediction from the link model's LoS / NLoS capacities; the measured limit rules at the UAV);
- **NLoS**: ``1 - P``.

The planner's objective is then expected flight time plus ``w`` times expected NLoS time (its
time-to-go field marches at the expected speeds); ``w`` is ``planning.plus.nlos_weight`` (unset:
``planning.nlos_weight``, the paper's equal weighting).

**Learning.** At every step the mission reports the speed limit in force and the last CSI
verdict (:meth:`ExplorerStrategy.observe_link`); the step is labelled with the state the map
proves at the UAV where it proves one, else with the verdict.

**Active perception.** At each frame the camera's heading is chosen among headings every
``perception_heading_step_deg`` that keep every point of the plan within braking reach
(``v_max^2 / (2 a_max)`` + safety margin + two cells, the reach of the mission's
stop-before-unobserved rule) ``perception_guard_deg`` inside the horizontal field of view, so
the path the UAV may fly next stays observed. The score of a heading is the expected
information on the route's link states: for route points ``q_k`` every
``perception_route_stride_s`` of plan time, ``P_k (1 - P_k)`` (the variance of the link state
there) times the share of the *undecided* cells of the ray ``q_k -> BS`` (proven bounds that
straddle the ray's height, streets excepted under the lots prior) that lie in the heading's view
(range, the horizontal angle of view and the vertical one round the camera's pitch; occlusion
ignored). The camera turns from the velocity only when the best heading gains more than
``perception_min_gain``; hovering, and without a plan, it does what every strategy does (the
mission's default). Safety does not depend on the heading: the
mission's stop-before-unobserved rule and the planner's gate read the explored map, i.e. what
the camera actually observed.

Three registered strategies are the ablations: ``ecaaf-plus-prior`` (the probabilistic map and
CSI, the offloading model's speeds), ``ecaaf-plus-speed`` (+ the learned speed belief) and
``ecaaf-plus`` (+ active perception).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ecaaf.config import PlanningConfig
from ecaaf.errors import InputError
from ecaaf.mapping.explored import ExploredMap
from ecaaf.mapping.plosmap import NO_LOT
from ecaaf.mapping.radiomap import direction_bins
from ecaaf.offload.speed_belief import LearnedSpeedBelief
from ecaaf.planning.belief import FloatArray
from ecaaf.planning.expected_link import ExpectedLinkSpeeds, trilinear
from ecaaf.planning.strategies import Strategy, StrategyInputs, cautious_heights_m, register_strategy

__all__ = ["PLUS_STRATEGIES", "CsiOverlay", "ExplorerSettings", "ExplorerStrategy", "PerceptionSettings"]

#: The ``ecaaf-plus`` strategies: name -> (learned speed belief, active perception).
PLUS_STRATEGIES: dict[str, tuple[bool, bool]] = {
    "ecaaf-plus-prior": (False, False),
    "ecaaf-plus-speed": (True, False),
    "ecaaf-plus": (True, True),
}

#: Queries of at least this many points are memoised until the belief changes (the field's
#: 50 k cell centres, asked for the speed and then for the NLoS).
MEMO_MIN_POINTS = 1024
#: Queries of fewer points trace their rays exactly (~60 us a ray); larger ones read the tables.
EXACT_MAX_POINTS = 16


class CsiOverlay:
    """The serving BS's CSI verdicts per BS-centred direction bin (module docstring).

    ``nlos_from_m[bin]``: the nearest distance from the BS of an NLoS verdict (inf: none);
    ``los_to_m[bin]``: the farthest distance of a LoS verdict (-inf: none).
    """

    def __init__(self, bs_xyz_m: FloatArray, az_bin_deg: float, el_bin_deg: float) -> None:
        if not (az_bin_deg > 0 and el_bin_deg > 0):
            raise InputError(f"CSI direction bins must be positive (got {az_bin_deg}, {el_bin_deg})")
        self.bs_xyz_m = np.asarray(bs_xyz_m, dtype=np.float64).reshape(3)
        self.az_bin_deg, self.el_bin_deg = float(az_bin_deg), float(el_bin_deg)
        n = math.ceil(360.0 / az_bin_deg) * math.ceil(180.0 / el_bin_deg)
        self.nlos_from_m = np.full(n, np.inf)
        self.los_to_m = np.full(n, -np.inf)
        self.verdicts = 0  # verdicts taken into account
        self._memo: tuple[FloatArray, NDArray[np.int32], FloatArray] | None = None

    def bins(self, xyz_m: FloatArray) -> tuple[NDArray[np.int32], FloatArray]:
        """(direction bin, distance from the BS in m) of points (..., 3); a large query's are
        kept (the field's cell centres are the same every time)."""
        p = np.asarray(xyz_m, dtype=np.float64)
        memo = self._memo
        if memo is not None and memo[0].shape == p.shape and np.array_equal(memo[0], p):
            return memo[1], memo[2]
        out = (
            direction_bins(self.bs_xyz_m, p, self.az_bin_deg, self.el_bin_deg),
            np.linalg.norm(p - self.bs_xyz_m, axis=-1),
        )
        if p.size >= 3 * MEMO_MIN_POINTS:
            self._memo = (p.copy(), *out)
        return out

    def add(self, uav_xyz_m: FloatArray, los: bool) -> None:
        b, d = self.bins(np.asarray(uav_xyz_m, dtype=np.float64).reshape(1, 3))
        if los:
            self.los_to_m[b[0]] = max(self.los_to_m[b[0]], float(d[0]))
        else:
            self.nlos_from_m[b[0]] = min(self.nlos_from_m[b[0]], float(d[0]))
        self.verdicts += 1

    def fold(self, xyz_m: FloatArray, p_los: FloatArray) -> FloatArray:
        """``p_los`` at points (..., 3) with the verdicts folded in; proven states (0, 1) kept."""
        if self.verdicts == 0:
            return p_los
        b, d = self.bins(xyz_m)
        undecided = (p_los > 0.0) & (p_los < 1.0)
        out = np.where(undecided & (d <= self.los_to_m[b]), 1.0, p_los)
        return np.where(undecided & (d >= self.nlos_from_m[b]), 0.0, out)


@dataclass(frozen=True)
class PerceptionSettings:
    """Active perception's numbers (``planning.plus`` and the camera, UAV and planning sections)."""

    fov_h_rad: float
    fov_v_rad: float
    pitch_rad: float  # the camera's axis above the horizon (negative: down)
    range_m: float
    reach_m: float  # the stop-before-unobserved rule's braking reach
    heading_step_rad: float
    guard_rad: float
    route_stride_s: float
    plan_dt_s: float
    min_gain: float


@dataclass(frozen=True)
class ExplorerSettings:
    """What an explorer is configured with besides its maps."""

    max_speed_mps: float
    predict_interference: bool
    csi_az_bin_deg: float
    csi_el_bin_deg: float
    nlos_weight: float | None
    altitude_edges_m: tuple[float, ...]
    distance_edges_m: tuple[float, ...]
    state_strength_s: float
    bin_strength_s: float
    current_radius_m: float
    perception: PerceptionSettings

    @classmethod
    def from_scenario(cls, scenario: Any) -> ExplorerSettings:
        pl, plus, uav, vis = scenario.planning, scenario.planning.plus, scenario.uav, scenario.vision
        reach = (
            uav.max_speed_mps**2 / (2 * uav.max_accel_mps2) + pl.safety_margin_m + 2 * scenario.area.cell_m
        )
        return cls(
            max_speed_mps=uav.max_speed_mps,
            predict_interference=plus.predict_interference,
            csi_az_bin_deg=scenario.radiomap.nlos_azimuth_bin_deg,
            csi_el_bin_deg=scenario.radiomap.nlos_elevation_bin_deg,
            nlos_weight=plus.nlos_weight,
            altitude_edges_m=tuple(plus.speed_altitude_edges_m),
            distance_edges_m=tuple(plus.speed_distance_edges_m),
            state_strength_s=plus.speed_state_strength_s,
            bin_strength_s=plus.speed_bin_strength_s,
            current_radius_m=plus.speed_current_radius_m,
            perception=PerceptionSettings(
                fov_h_rad=math.radians(vis.fov_h_deg),
                fov_v_rad=math.radians(vis.fov_v_deg),
                pitch_rad=math.radians(vis.pitch_deg),
                range_m=vis.max_range_m,
                reach_m=reach,
                heading_step_rad=math.radians(plus.perception_heading_step_deg),
                guard_rad=math.radians(plus.perception_guard_deg),
                route_stride_s=plus.perception_route_stride_s,
                plan_dt_s=pl.dt_s,
                min_gain=plus.perception_min_gain,
            ),
        )


def _wrap(a: FloatArray) -> FloatArray:
    """Angles wrapped into [-pi, pi)."""
    return np.asarray((a + np.pi) % (2 * np.pi) - np.pi, dtype=np.float64)


@dataclass(eq=False)
class ExplorerStrategy:
    """The ``ecaaf-plus`` belief and hooks (module docstring); ``plos_map`` is a
    :class:`~ecaaf.mapping.plosmap.ProbabilisticRadioMap` over ``explored`` with tables for
    ``serving_bs`` (and for the interferers of ``link_speeds`` when it predicts interference);
    ``link_speeds`` the per-state speed model on the same grid."""

    explored: ExploredMap
    plos_map: Any
    serving_bs: int
    settings: ExplorerSettings
    link_speeds: ExpectedLinkSpeeds
    learn_speed: bool = True
    active_perception: bool = True
    name: str = "ecaaf-plus"
    csi: CsiOverlay = field(init=False)
    speed_belief: LearnedSpeedBelief = field(init=False)
    #: The last step's position and speed limit (the measured limit rules there).
    current: tuple[FloatArray, float] | None = field(default=None, init=False)
    _version: int = field(default=0, init=False, repr=False)
    _memo: tuple[int, FloatArray, FloatArray, FloatArray | None] | None = field(
        default=None, init=False, repr=False
    )

    def __post_init__(self) -> None:
        pm, b, s = self.plos_map, self.serving_bs, self.settings
        if b not in pm.active:
            raise InputError(f"the probabilistic radio map has no tables for the serving BS {b}")
        bs = np.asarray(pm.bs_xyz_m[b], dtype=np.float64)
        self._lo = np.array([pm.x_m[0], pm.y_m[0], pm.z_m[0]])
        self._hi = np.array([pm.x_m[-1], pm.y_m[-1], pm.z_m[-1]])
        self.csi = CsiOverlay(bs, s.csi_az_bin_deg, s.csi_el_bin_deg)
        ls = self.link_speeds
        self._interferers = ls.others if ls.interference else ()
        missing = [i for i in self._interferers if i not in pm.active]
        if missing:
            raise InputError(f"the probabilistic radio map has no tables for the interferers {missing}")
        self._others_memo: tuple[FloatArray, FloatArray] | None = None
        self._pending: list[tuple[FloatArray, float, bool | None, float]] = []
        self.speed_belief = LearnedSpeedBelief(
            self._model_speeds,
            bs,
            s.max_speed_mps,
            altitude_edges_m=s.altitude_edges_m,
            distance_edges_m=s.distance_edges_m,
            state_strength_s=s.state_strength_s,
            bin_strength_s=s.bin_strength_s,
            current_radius_m=s.current_radius_m,
        )
        lots = getattr(pm.prior, "lots", None)
        self._street = np.asarray(lots) == NO_LOT if lots is not None and pm.prior.layout == "lots" else None

    # -- obstacles (as ECAAF) ------------------------------------------------------------------
    @property
    def cell_m(self) -> float:
        return self.explored.cell_m

    @property
    def obstacle_heights_m(self) -> FloatArray:
        return self.explored.lower_m

    def cautious_heights_m(self, margin_m: float, window: tuple[slice, slice] | None = None) -> FloatArray:
        """:func:`ecaaf.planning.strategies.cautious_heights_m` of the explored map."""
        return cautious_heights_m(self.explored, margin_m, window)

    @property
    def observed_mask(self) -> Any:
        return self.explored.observed

    # -- the link belief -----------------------------------------------------------------------
    def _clamp(self, xyz_m: FloatArray) -> FloatArray:
        p = np.asarray(xyz_m, dtype=np.float64)
        if not np.all(np.isfinite(p)):
            raise InputError("belief query contains NaN or infinity")
        return np.clip(p, self._lo, self._hi)

    def _raw_los(self, bss: tuple[int, ...], flat: FloatArray) -> FloatArray:
        """P(LoS) of the rays of BSs ``bss`` to points (n, 3) of the grid's volume, (len(bss), n):
        for a few points (a step's position) the rays traced exactly; for the MPC's stages the
        tables' interpolation (their pending columns recomputed); for the field's cells every
        pending column recomputed and the tables read in one pass."""
        pm = self.plos_map
        n = flat.shape[0]
        if n <= EXACT_MAX_POINTS:
            prob = np.stack([pm.los_probability(b, flat) for b in bss])
        elif n < MEMO_MIN_POINTS:
            prob = np.stack([pm.query(b, flat).p_los for b in bss])
        else:
            prob = trilinear(pm.x_m, pm.y_m, pm.z_m, pm.p_los[list(bss)], flat)
        return np.clip(np.asarray(prob, dtype=np.float64), 0.0, 1.0)

    def los_probability_at(self, xyz_m: FloatArray) -> FloatArray:
        """P(LoS) to the serving BS at points (..., 3): the probabilistic map with CSI folded in
        (points clamped into the map's grid)."""
        p = self._clamp(xyz_m)
        flat = np.ascontiguousarray(p.reshape(-1, 3))
        return self.csi.fold(flat, self._raw_los((self.serving_bs,), flat)[0]).reshape(p.shape[:-1])

    def _model_speeds(self, xyz_m: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The per-state speeds of :attr:`link_speeds` at points (..., 3) (the learned belief's
        model); the interferers' P(LoS) of the query in progress are reused."""
        p = self._clamp(xyz_m)
        flat = np.ascontiguousarray(p.reshape(-1, 3))
        others = None
        if self._interferers:
            memo = self._others_memo
            if memo is not None and memo[0].shape == flat.shape and np.array_equal(memo[0], flat):
                others = memo[1]
            else:
                others = self._raw_los(self._interferers, flat)
        v_los, v_nlos = self.link_speeds.state_speeds_mps(flat, others)
        return v_los.reshape(p.shape[:-1]), v_nlos.reshape(p.shape[:-1])

    def _belief(self, xyz_m: FloatArray, with_speed: bool) -> tuple[FloatArray, FloatArray | None]:
        """(P(LoS), expected speed limit or None) at points (..., 3); a large query's pair is
        memoised until the belief changes (the field asks for the speed, then the NLoS)."""
        p = np.asarray(xyz_m, dtype=np.float64)
        memo = self._memo
        big = p.size >= 3 * MEMO_MIN_POINTS
        if big and memo is not None and memo[0] == self._version and memo[1].shape == p.shape:
            if np.array_equal(memo[1], p):
                return memo[2], memo[3]
        flat = np.ascontiguousarray(self._clamp(p).reshape(-1, 3))
        if not (with_speed or big):
            return self.csi.fold(flat, self._raw_los((self.serving_bs,), flat)[0]).reshape(p.shape[:-1]), None
        self._learn()
        bss = (self.serving_bs, *self._interferers)
        raw = self._raw_los(bss, flat)
        prob = self.csi.fold(flat, raw[0]).reshape(p.shape[:-1])
        if self._interferers:
            self._others_memo = (flat, raw[1:])
        cur = self.current if self.learn_speed else None
        speed = self.speed_belief.expected_speed_limit_mps(
            flat.reshape(p.shape),
            prob,
            current_m=None if cur is None else cur[0],
            measured_mps=None if cur is None else cur[1],
        )
        if big:
            for arr in (prob, speed):
                arr.flags.writeable = False
            self._memo = (self._version, p.copy(), prob, speed)
        return prob, speed

    @property
    def belief_version(self) -> int:
        """Counts the changes of the belief (map, CSI and link observations): what
        :meth:`predicted_speed_limit_mps` and :meth:`predicted_nlos` answer changes only with it."""
        return self._version

    def predicted_speed_limit_mps(self, xyz_m: FloatArray) -> FloatArray:
        speed = self._belief(xyz_m, True)[1]
        assert speed is not None
        return speed

    def predicted_nlos(self, xyz_m: FloatArray) -> FloatArray:
        return 1.0 - self._belief(xyz_m, False)[0]

    # -- hooks ---------------------------------------------------------------------------------
    def planning_config(self, planning: PlanningConfig) -> PlanningConfig:
        """The planning section with this strategy's NLoS weight (unset: unchanged)."""
        w = self.settings.nlos_weight
        return planning if w is None else planning.model_copy(update={"nlos_weight": float(w)})

    def observe_map(self, changed_ix: Any, changed_iy: Any) -> None:
        if np.asarray(changed_ix).size:
            self.plos_map.update(self.explored, changed_ix, changed_iy)
            self._version += 1

    def observe_csi(self, uav_xyz_m: FloatArray, inferred_los: Any) -> None:
        p = np.asarray(uav_xyz_m, dtype=np.float64).reshape(3)
        los = bool(np.asarray(inferred_los).reshape(-1)[0])
        proven = float(self._raw_los((self.serving_bs,), self._clamp(p)[None])[0, 0])
        if (los and proven <= 0.0) or (not los and proven >= 1.0):
            return  # the map proves the opposite
        self.csi.add(p, los)
        self._version += 1

    def observe_link(
        self, uav_xyz_m: FloatArray, speed_limit_mps: float, inferred_los: bool | None, dt_s: float
    ) -> None:
        """Learn from the speed limit the link allowed over one step of ``dt_s`` at the UAV,
        labelled with the state the map proves there, else the last CSI verdict (no label yet:
        nothing learnt). Steps are learnt in batches, before the belief's next speed query."""
        if not self.learn_speed:
            return
        p = self._clamp(np.asarray(uav_xyz_m, dtype=np.float64).reshape(3))
        self.current = (p.copy(), float(speed_limit_mps))
        self._version += 1
        self._pending.append((p, float(speed_limit_mps), inferred_los, float(dt_s)))
        if len(self._pending) >= EXACT_MAX_POINTS:
            self._learn()

    def _learn(self) -> None:
        """Feed the pending steps to the speed belief."""
        if not self._pending:
            return
        pts = np.stack([q[0] for q in self._pending])
        proven = self._raw_los((self.serving_bs,), pts)[0]
        verdict = np.array([np.nan if q[2] is None else float(q[2]) for q in self._pending])
        label = np.where(proven >= 1.0, 1.0, np.where(proven <= 0.0, 0.0, verdict))
        keep = np.isfinite(label)
        limits = np.array([q[1] for q in self._pending])
        dts = np.array([q[3] for q in self._pending])
        self._pending.clear()
        if keep.any():
            self.speed_belief.observe(pts[keep], label[keep], limits[keep], dts[keep])

    def camera_yaw_rad(
        self,
        uav_xyz_m: FloatArray,
        velocity_mps: FloatArray,
        route_m: FloatArray | None,
        default_yaw_rad: float,
    ) -> float:
        """The heading of the next frame (module docstring); ``default_yaw_rad`` when not active,
        hovering, without a plan, or when no heading gains enough."""
        if not self.active_perception or route_m is None:
            return default_yaw_rad
        v = np.asarray(velocity_mps, dtype=np.float64).reshape(3)
        if math.hypot(v[0], v[1]) <= 0.2:
            return default_yaw_rad
        yaws = self.candidate_headings(uav_xyz_m, route_m, default_yaw_rad)
        if yaws.size <= 1:
            return default_yaw_rad
        scores = self.heading_scores(uav_xyz_m, route_m, yaws)
        k = int(np.argmax(scores))
        if scores[k] - scores[0] > self.settings.perception.min_gain:
            return float(yaws[k])
        return default_yaw_rad

    def candidate_headings(
        self, uav_xyz_m: FloatArray, route_m: FloatArray, default_yaw_rad: float
    ) -> FloatArray:
        """Headings (the default first) keeping the plan within braking reach in view."""
        ps = self.settings.perception
        p = np.asarray(uav_xyz_m, dtype=np.float64).reshape(3)
        path = np.vstack([p[None], np.asarray(route_m, dtype=np.float64).reshape(-1, 3)])
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
        near = path[(arc <= ps.reach_m)]
        d = near[:, :2] - p[:2]
        far = np.hypot(d[:, 0], d[:, 1]) > self.cell_m  # the UAV's own cell has no direction
        az = np.arctan2(d[far, 1], d[far, 0])
        n = max(1, round(math.pi / ps.heading_step_rad))
        offsets = np.arange(-n, n + 1) * ps.heading_step_rad
        offsets = offsets[np.abs(offsets) < math.pi - 1e-9]
        offsets = offsets[np.argsort(np.abs(offsets), kind="stable")]  # 0 first
        yaws = _wrap(default_yaw_rad + offsets)
        half = 0.5 * ps.fov_h_rad - ps.guard_rad
        if az.size:
            ok = np.all(np.abs(_wrap(az[None, :] - yaws[:, None])) <= half, axis=1)
            if not ok[0]:
                return yaws[:1]
            yaws = yaws[ok]
        return yaws

    def heading_scores(self, uav_xyz_m: FloatArray, route_m: FloatArray, yaws: FloatArray) -> FloatArray:
        """The expected information on the route's link states seen at each heading."""
        ps = self.settings.perception
        p = np.asarray(uav_xyz_m, dtype=np.float64).reshape(3)
        route = np.asarray(route_m, dtype=np.float64).reshape(-1, 3)
        stride = max(1, round(ps.route_stride_s / ps.plan_dt_s))
        q = np.vstack([p[None], route[stride::stride]])
        prob = self.los_probability_at(q)
        weight = prob * (1.0 - prob)
        scores = np.zeros(yaws.size)
        if not np.any(weight > 1e-6):
            return scores
        bs = self.csi.bs_xyz_m
        c = self.cell_m
        lo, up = self.explored.lower_m, self.explored.upper_m
        nx, ny = lo.shape
        for qk, wk in zip(q, weight, strict=True):
            if wk <= 1e-6:
                continue
            n = max(2, math.ceil(math.hypot(*(bs[:2] - qk[:2])) / c) + 1)
            t = np.linspace(0.0, 1.0, n)[:, None]
            s = qk[None, :] + t * (bs - qk)[None, :]
            ix = np.clip((s[:, 0] // c).astype(np.intp), 0, nx - 1)
            iy = np.clip((s[:, 1] // c).astype(np.intp), 0, ny - 1)
            undecided = (lo[ix, iy] <= s[:, 2]) & (s[:, 2] < up[ix, iy])
            if self._street is not None:
                undecided &= ~self._street[ix, iy]
            if not undecided.any():
                continue
            u = s[undecided] - p
            dxy = np.hypot(u[:, 0], u[:, 1])
            # rows span the pitched axis +- fov_v / 2 (columns share an azimuth: vision.camera)
            ok = (np.linalg.norm(u, axis=1) <= ps.range_m) & (
                np.abs(np.arctan2(u[:, 2], dxy) - ps.pitch_rad) <= 0.5 * ps.fov_v_rad
            )
            az = np.arctan2(u[:, 1], u[:, 0])
            seen = ok[None, :] & (np.abs(_wrap(az[None, :] - yaws[:, None])) <= 0.5 * ps.fov_h_rad)
            scores += wk * seen.sum(axis=1) / undecided.sum()
        return scores


def expected_link_speeds(
    plos_map: Any,
    serving_bs: int,
    speed_model: Any,
    sinr_model: Any,
    interference: bool,
) -> ExpectedLinkSpeeds:
    """The per-state speed model on ``plos_map``'s grid: its link model's gains for every BS
    (interferers seen through the UAV antenna as the map's link aims it) and its capacities."""
    pm = plos_map
    pts = np.stack(np.meshgrid(pm.x_m, pm.y_m, pm.z_m, indexing="ij"), axis=-1)
    link = pm.link
    both = getattr(link, "gain_tables_db", None)
    gains = [
        both(bs, pts)
        if both is not None
        else (
            link.gain_db(bs, pts, np.full(pts.shape[:-1], True)),
            link.gain_db(bs, pts, np.full(pts.shape[:-1], False)),
        )
        for bs in pm.bs_xyz_m
    ]
    return ExpectedLinkSpeeds(
        (pm.x_m, pm.y_m, pm.z_m),
        serving_bs,
        (pm.capacity_los_bps[serving_bs], pm.capacity_nlos_bps[serving_bs]),
        (np.stack([g[0] for g in gains]), np.stack([g[1] for g in gains])),
        speed_model,
        sinr_model,
        interference,
    )


def _explorer(name: str, inputs: StrategyInputs) -> Strategy:
    explored, pm, scenario, sinr = inputs.need(
        name, "explored", "probabilistic_radio_map", "scenario", "downlink_sinr_db"
    )
    learn, active = PLUS_STRATEGIES[name]
    settings = ExplorerSettings.from_scenario(scenario)
    speeds = expected_link_speeds(
        pm, inputs.serving_bs, inputs.speed_model, sinr, settings.predict_interference
    )
    return ExplorerStrategy(explored, pm, inputs.serving_bs, settings, speeds, learn, active, name)


def _factory(name: str) -> Callable[[StrategyInputs], Strategy]:
    def make(inputs: StrategyInputs) -> Strategy:
        return _explorer(name, inputs)

    return make


for _name in PLUS_STRATEGIES:
    register_strategy(_name)(_factory(_name))
