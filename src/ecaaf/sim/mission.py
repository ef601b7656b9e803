"""The closed-loop mission (paper Fig. 4): one step reads top to bottom as the figure.

Per step of ``mission.dt_s`` (default 0.1 s):

1. **truth** — the true city and channel give the true link state to every BS and what the
   link can carry (uplink capacity to the serving BS, downlink SINR and capacity);
2. **offloading decision** — the achievable map-update rate of edge processing (uplink
   transfer + edge time + downlink transfer, lost messages: below the downlink SINR threshold,
   or with the fading model the expected delivery and retransmission delay of
   :mod:`ecaaf.offload.delivery`) against onboard processing; the higher rate wins (paper
   Sec. V) and sets the speed limit in force, ``v = min(v_max, rate / frames_per_m)`` (Sec. IV-B);
3. **capture** — mapping frames are rendered from the true city and handed to the edge server
   or the onboard SLAM; their features arrive after the mode's latency (or never, if lost; with
   the fading model each message's delivery and delay are drawn from the stream
   ``rng("offload", "delivery", strategy)``);
4. **map update** — arrived features grow the explored map; the strategy updates its belief
   (ECAAF: the radio map, incrementally);
5. **CSI** — at each replanning the serving BS infers the link state from CSI at the actual
   position and the strategy may correct its radio map with it (ECAAF);
6. **replanning** — every ``planning.replan_period_s`` the MPC replans on the belief;
7. **flight** — the UAV follows the plan, never faster than the limit in force;
8. **record** — one trace row.

Handover (the scenario's ``[handover] mode = "a3"``, off by default: one serving BS for the whole
mission): at stage 1 the UAV also measures every BS and the A3 event may hand it over
(:mod:`ecaaf.sim.handover`); a handover executes at the next step's start (true link, edge server
and the strategy's link belief move to the new BS) and its interruption forces onboard SLAM at
stage 2 for its duration.

Faults (the scenario's ``[faults]``, off by default) enter at the stage where each lives, through
:class:`~ecaaf.sim.faults.FaultInjector`: uplink drops at 1, edge outages at 2-3, downlink loss
bursts and pose-noise spikes at 3, wrong CSI verdicts at 5, solver failures at 6.

Frames: the speed limit follows the full achievable update rate, but only
``mission.mapping_frame_rate_hz`` frames per second are actually rendered and fused (consecutive
frames at 2 frames/m overlap almost entirely; rendering all of them would only cost time).

Map reuse (paper Sec. VI; ``prior_map``, a :class:`~ecaaf.mapping.mapfile.MapState` of an
earlier mission in the same city): the mission starts from that explored map (and ECAAF from
its CSI corrections). The UAV is *over known space* when its planned path from where it is out
to braking reach at full speed (``v_max^2 / 2 a_max`` + safety margin + 2 cells, as
stop-before-unobserved) lies in space the prior map proves free, its own cell included. Then
the map-update rate does not bound its speed and no mapping frame is captured (the paper:
"the video processing is avoided"); near the edge of known space the limit in force is
``min(v_max, max(update limit, speed it can stop from before unknown space))``
(:func:`~ecaaf.offload.model.speed_limit_over_known_mps`), and stop-before-unobserved on the
current map still applies. The planner plans with ``v_max`` where the prior map proves a point
free (:class:`~ecaaf.planning.known_space.KnownSpaceBelief`). Without ``prior_map`` none of this
runs: the mission is the paper's, bit for bit.
"""

from __future__ import annotations

import logging
import math
import time
from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ecaaf.comm.csi import CsiLosInference, CsiTally
from ecaaf.config import Scenario
from ecaaf.errors import InputError
from ecaaf.geometry.los import LOS, NLOS
from ecaaf.mapping.explored import ExploredMap
from ecaaf.mapping.mapfile import MapState
from ecaaf.mapping.radiomap import LinkTableBank
from ecaaf.offload.edge import default_processors
from ecaaf.offload.model import ModeDecision, OffloadModel, speed_limit_mps, speed_limit_over_known_mps
from ecaaf.planning.belief import PlannerBelief
from ecaaf.planning.known_space import KnownSpaceBelief
from ecaaf.planning.planner import OnlinePlanner
from ecaaf.planning.strategies import Strategy, make_strategy
from ecaaf.planning.trajectory import Plan
from ecaaf.sim import flight
from ecaaf.sim.faults import FAULT_COLUMN, FaultInjector
from ecaaf.sim.handover import HandoverControl
from ecaaf.sim.trace import (
    INTERRUPTED_COLUMN,
    MissionResult,
    ProcessingMode,
    SolverStats,
    SolverStatus,
    TraceRecorder,
)
from ecaaf.sim.truth import TrueChannel, TrueLink, pick_serving_bs
from ecaaf.sim.wiring import PlanningRadioMap, predicted_state, strategy_inputs
from ecaaf.vision.camera import DepthCamera
from ecaaf.vision.slam import SlamFeatures
from ecaaf.world.city import City

FloatArray = NDArray[np.float64]

log = logging.getLogger(__name__)
#: Wall-clock interval of the progress log lines of a running mission, s.
PROGRESS_EVERY_WALL_S = 5.0


@dataclass(frozen=True)
class Sensed:
    """What stages 1-5 of a step found (:meth:`Mission.sense`)."""

    position_m: FloatArray  # (3,) the UAV at the step's start
    link: TrueLink  # the true link there
    decision: ModeDecision  # the offloading mode, map-update rate and speed limit in force
    replan_due: bool  # a replanning step (the serving BS reported CSI)
    solver_fault: bool = False  # an injected MPC solver failure at this replanning ([faults])
    known_limit_mps: float | None = None  # with a reused map: the limit in force (module doc)

    @property
    def speed_limit_mps(self) -> float:
        """The speed limit in force: the map-update limit, or over a reused map's known space
        the higher limit it allows."""
        return self.decision.speed_limit_mps if self.known_limit_mps is None else self.known_limit_mps


@dataclass
class FrameCount:
    """Mapping frames of a mission: rendered and processed at the edge (offloaded) or onboard,
    and those not captured because the UAV was over known space (map reuse)."""

    edge: int = 0
    local: int = 0
    skipped_known: int = 0

    @property
    def processed(self) -> int:
        return self.edge + self.local

    def to_dict(self) -> dict[str, int]:
        return {"edge": self.edge, "local": self.local, "skipped_known": self.skipped_known}


@dataclass(frozen=True)
class CommandReport:
    """How a velocity command was flown (:meth:`Mission.act_velocity`), m/s."""

    command_mps: FloatArray  # (3,) as given
    fenced_mps: FloatArray  # (3,) after the altitude-band and area fences
    speed_limit_mps: float  # the map-update speed limit in force
    unobserved_cap_mps: float  # stop-before-unobserved (inf: nothing unobserved within reach)
    speed_mps: float  # the speed flown at the step's end
    geofence_held: bool  # the position was held at the area's or the altitude band's edge


@dataclass(frozen=True)
class _InFlight:
    arrival_s: float
    features: SlamFeatures
    edge: bool = False  # processed by the serving BS's edge server (lost at a handover)


class Mission:
    """One strategy flying from ``start_m`` to ``destination_m`` through ``city``.

    Args:
        scenario: the scenario (radio, UAV, vision, offloading, planning, mission settings).
        city: the true city (the UAV does not know it; only the truth and GlobeMap read it).
        start_m, destination_m: (x, y, z) in m, area frame; both in free space.
        strategy: a registered strategy name (``"baseline"``, ``"ecaaf"``, ``"globemap"`` or
            one of :func:`ecaaf.register_strategy`).
        prior_map: the map state an earlier mission in this city ended with (map reuse, module
            doc); None (default): the UAV knows nothing of the city at take-off.
        link_tables: a bank the radio maps take their gain and direction-bin tables from, for a
            caller that flies many missions (:class:`~ecaaf.mapping.radiomap.LinkTableBank`:
            the same bits as computing them); None (default): computed for this mission.

    :meth:`run` flies until arrival, the time limit, a collision, a destination the belief
    cannot reach (``unreachable``) or a planner stall (``stalled``) and returns the :class:`~ecaaf.sim.trace.MissionResult` (one trace row per
    ``mission.dt_s``); :meth:`step` advances one step (the paper's Fig. 4, top to bottom).
    """

    def __init__(
        self,
        scenario: Scenario,
        city: City,
        start_m: FloatArray,
        destination_m: FloatArray,
        strategy: str,
        prior_map: MapState | None = None,
        link_tables: LinkTableBank | None = None,
    ) -> None:
        self.scenario, self.city = scenario, city
        self.start_m = np.asarray(start_m, dtype=np.float64).reshape(3)
        self.goal_m = np.asarray(destination_m, dtype=np.float64).reshape(3)
        for name, p in (("start", self.start_m), ("destination", self.goal_m)):
            if not bool(city.is_free(p)):
                raise InputError(f"{name} ({p[0]:.1f}, {p[1]:.1f}, {p[2]:.1f}) m lies inside a building")
        rc = scenario.radiomap
        self.csi_bin_deg = (rc.nlos_azimuth_bin_deg, rc.nlos_elevation_bin_deg)
        if prior_map is not None:
            prior_map.check_city(city)
            if prior_map.csi_bin_deg != self.csi_bin_deg:
                raise InputError(
                    f"saved map has CSI bins of {prior_map.csi_bin_deg[0]:g} x {prior_map.csi_bin_deg[1]:g} deg, "
                    f"radiomap.nlos_azimuth/elevation_bin_deg are {self.csi_bin_deg[0]:g} x {self.csi_bin_deg[1]:g}"
                )
        self.prior_map = prior_map
        self.serving = pick_serving_bs(scenario, city, self.start_m, self.goal_m)
        self.initial_serving = self.serving  # at take-off (``serving`` follows any handover)
        self.truth = TrueChannel(scenario, city, self.serving, scenario.rng("truth", "shadowing", strategy))
        self.explored = (
            ExploredMap.empty(city.shape, city.cell_m, prior_max_m=scenario.city.height_max_m)
            if prior_map is None
            else prior_map.explored.copy()
        )
        self.camera = DepthCamera(scenario.vision)
        self.edge, self.onboard = default_processors(scenario)
        self.offload = OffloadModel(scenario.vision, scenario.offload, scenario.uav, radio=scenario.radio)
        self._delivery_rng = scenario.rng("offload", "delivery", strategy)  # fading model only
        self.csi = CsiLosInference(scenario.csi, scenario.radio.los_rician_k_db)
        self.csi_tally = CsiTally()  # the BS's verdicts at the UAV's actual positions vs the truth
        self._csi_rng = scenario.rng("csi", strategy)
        self.strategy: Strategy = make_strategy(
            strategy,
            strategy_inputs(strategy, scenario, city, self.serving, self.explored, self.offload, link_tables),
        )
        #: What the planner plans with: the strategy, over a reused map's known space at v_max.
        self.belief: PlannerBelief = self.strategy
        self._known_upper_m: FloatArray | None = None  # the reused map's proven roof bounds
        if prior_map is not None:
            rm = self._radio_map()
            if rm is not None:
                rm.radio_map.restore_nlos_bins(self.serving, prior_map.csi_nlos_bins[self.serving])
            self._known_upper_m = prior_map.explored.upper_m.copy()
            self.belief = KnownSpaceBelief(self.strategy, self._known_upper_m, scenario.uav.max_speed_mps)
        # A strategy may weigh its objective differently (the planning section it plans with).
        own_planning = getattr(self.strategy, "planning_config", None)
        planning = own_planning(scenario.planning) if own_planning is not None else scenario.planning
        self.planner = OnlinePlanner(planning, scenario.uav, city.size_m, self.goal_m)
        self.trace = TraceRecorder()
        self.faults = FaultInjector(scenario)  # hands everything back unchanged with no fault enabled
        #: The A3 handover ([handover] mode = "a3"); None: one serving BS for the whole mission.
        self.handover: HandoverControl | None = None
        self._interrupted_rows: list[bool] = []
        self.handover_lost_messages = 0  # edge replies in flight at a handover, lost
        if scenario.handover.mode == "a3":
            if getattr(self.strategy, "switch_serving_bs", None) is None:
                raise InputError(f"strategy {strategy!r} cannot follow a handover (no switch_serving_bs)")
            bs_xyz = np.stack([b.position_m for b in city.stations])
            self.handover = HandoverControl(scenario, bs_xyz, self.serving, strategy)
        # state
        self.t_s = 0.0
        self.p = self.start_m.copy()
        self.v = np.zeros(3)
        self.plan: Plan | None = None
        self._tau_s = 0.0  # how far along the current plan (plan time, s) the UAV has flown
        self._scan_yaw_rad = 0.0  # camera heading while hovering with nowhere to go
        d0 = self.goal_m - self.start_m
        #: The mapping camera's heading (the last frame's; the first frame looks at the goal).
        self.camera_yaw_rad = math.atan2(d0[1], d0[0])
        self._next_replan_s = 0.0
        self._frame_credit = 0.0
        self._next_render_s = 0.0
        self._feature_bits = 0.0  # size of the last feature message (0 before the first)
        self._in_flight: deque[_InFlight] = deque()
        self._coverage = self.explored.coverage()  # refreshed by _receive_features after merges
        self.map_version = 0  # counts the merges that changed the explored map
        #: The explored map's unobserved_upper_m, built at the first velocity command and then
        #: kept current cell by cell at each merge (act_velocity's stop-before-unobserved).
        self._unobserved_upper_m: FloatArray | None = None
        self.last_csi_los: bool | None = None
        self.csi_reports = 0  # the serving BS's last CSI verdict (None before the first)
        self._last_stop_cap_mps = math.inf  # the stop-before-unobserved cap of the last step flown
        self._field_wall_s: list[float] = []  # time-to-go field wall time per replanning step
        self.prepare_s = 0.0  # the pre-flight field solve (OnlinePlanner.prepare), set by run
        self.frames = FrameCount()
        self._update_limit_mps = 0.0  # the step's map-update limit (reused map only)
        self._limit_in_force_mps: float | None = None  # the step's limit as flown (set by _fly)

    def _radio_map(self) -> PlanningRadioMap | None:
        """The strategy's radio map of its explored map (ECAAF's), if it has one."""
        rm = getattr(self.strategy, "radio_map", None)
        return (
            rm
            if isinstance(rm, PlanningRadioMap) and getattr(self.strategy, "explored", None) is self.explored
            else None
        )

    def map_state(self) -> MapState:
        """What this mission knows of the city now (its explored map and CSI corrections; a
        reused map's corrections of other stations kept), to save for a later mission."""
        bins = None if self.prior_map is None else self.prior_map.csi_nlos_bins.copy()
        rm = self._radio_map()
        if rm is not None:
            bins = rm.radio_map.sticky_nlos.copy() if bins is None else bins | rm.radio_map.sticky_nlos
        return MapState.of(self.strategy.name, self.city, self.explored, self.csi_bin_deg, bins)

    def _known_stop_mps(self, plan: Plan | None) -> float:
        """The speed from which the UAV can stop before its path leaves the space the reused map
        proves free (inf: not within braking reach at full speed; 0: its own cell is not)."""
        assert self._known_upper_m is not None
        if plan is None:
            return 0.0
        nx, ny = self._known_upper_m.shape
        c = self.city.cell_m
        ix = min(max(int(self.p[0] / c), 0), nx - 1)
        iy = min(max(int(self.p[1] / c), 0), ny - 1)
        if not self.p[2] > self._known_upper_m[ix, iy]:
            return 0.0
        return self._stop_before_unobserved_mps(plan, self._known_upper_m)

    # -- the step, as in Fig. 4 -------------------------------------------------------------------
    def step(self) -> str | None:
        """Advance one time step; return an end reason or ``None`` to go on.

        :meth:`sense` (stages 1-5), the strategy's replanning when due (6), :meth:`act` (7-8):
        a policy other than the MPC (:mod:`ecaaf.env`) calls :meth:`sense` and
        :meth:`act_velocity` instead of this method.
        """
        sensed = self.sense()
        status, replanned = SolverStatus.NOT_REPLANNED, False
        if sensed.replan_due:
            self.plan = self.planner.replan(
                self.belief,
                self.p,
                self.v,
                self.t_s,
                sensed.speed_limit_mps,
                solver_fault=sensed.solver_fault,
            )  # 6.
            self._field_wall_s.append(self.plan.field_wall_s)
            self._tau_s = 0.0
            status, replanned = _status_of(self.plan), True
            if self.plan.ends_mission:  # the last row: it starts no step
                self._record_sensed(sensed, status, replanned)
                return "stalled" if self.plan.stalled else "unreachable"
        return self.act(sensed, status, replanned)

    def sense(self) -> Sensed:
        """Stages 1-5 of a step: the true link, the offloading decision, the frames captured,
        the features that arrived merged into the explored map (the strategy told), and, when a
        replanning is due (every ``planning.replan_period_s``), the serving BS's CSI verdict."""
        p_k = self.p.copy()  # the row records the state at t_k and the velocity flown over the step
        self.faults.begin_step(self.t_s)
        ho = self.handover
        if ho is not None and (target := ho.begin_step()) is not None:
            self._hand_over(target)
        link = self.faults.truth_link(self.truth.link(self.p))  # 1. truth
        if ho is not None:  # the UAV measures every BS (the A3 event), and hears them
            ho.observe(self.p, link, self.truth.last_shadow_db)
            observe_stations = getattr(self.strategy, "observe_stations", None)
            if observe_stations is not None:
                observe_stations(ho.detected)
        decision = self.offload.decide(
            link.uplink_bps,
            link.downlink_bps,
            link.downlink_sinr_db,
            self._feature_bits,
            los=bool(link.los[self.serving]),
        )  # 2.
        decision = self.faults.offload_decision(decision)
        if ho is not None and ho.interrupted:
            decision = self._onboard(decision)
        self._limit_in_force_mps = None
        known_limit, over_known = None, False
        if self._known_upper_m is not None:
            self._update_limit_mps = decision.speed_limit_mps
            stop = self._known_stop_mps(self.plan)
            over_known = stop == math.inf
            known_limit = speed_limit_over_known_mps(
                decision.speed_limit_mps, stop, self.scenario.uav.max_speed_mps
            )
        self._capture(decision.mode, decision.frame_rate_hz, link, over_known)  # 3.
        changed = self._receive_features()  # 4.
        if changed[0].size:
            self.strategy.observe_map(*changed)
        due = self.t_s + 1e-9 >= self._next_replan_s
        solver_fault = False
        if due:
            injected = self.faults.replanning()
            self.last_csi_los = self._csi_report(link, injected.csi_error)  # 5.
            self.csi_reports += 1
            solver_fault = injected.solver_failure
            self._next_replan_s += self.scenario.planning.replan_period_s
        return Sensed(p_k, link, decision, due, solver_fault, known_limit)

    def _onboard(self, decision: ModeDecision) -> ModeDecision:
        """The decision while no data link exists (a handover interruption): onboard SLAM."""
        if decision.mode != "edge":
            return decision
        local = decision.local
        v = speed_limit_mps(
            local.update_rate_hz, self.scenario.vision.frames_per_m, self.scenario.uav.max_speed_mps
        )
        return ModeDecision("local", local.update_rate_hz, v, decision.edge, local)

    def _hand_over(self, target: int) -> None:
        """Serve the UAV from BS ``target``: the true link, the edge server (the old one's
        replies in flight are lost) and the strategy's link belief; the map stays onboard."""
        log.debug("%s: t = %.1f s handover BS%d -> BS%d", self.strategy.name, self.t_s, self.serving, target)
        self.serving = target
        self.truth.set_serving(target)
        kept = deque(m for m in self._in_flight if not m.edge)
        self.handover_lost_messages += len(self._in_flight) - len(kept)
        self._in_flight = kept
        self.strategy.switch_serving_bs(target)  # type: ignore[attr-defined]

    def act(
        self,
        sensed: Sensed,
        status: int = SolverStatus.NOT_REPLANNED,
        replanned: bool = False,
        stop_upper_m: FloatArray | None = None,
    ) -> str | None:
        """Stages 7-8 of a step: fly the current plan for ``mission.dt_s`` under the speed limit
        in force and stop-before-unobserved, record the row; return an end reason or ``None``.

        ``stop_upper_m``: the heights the UAV must stop before (default: the explored map's upper
        bounds, every cell not proven free)."""
        if stop_upper_m is None:
            self._fly(sensed.speed_limit_mps, self.scenario.mission.dt_s)  # 7.
        else:
            self._fly(sensed.speed_limit_mps, self.scenario.mission.dt_s, stop_upper_m)
        return self._close_step(sensed, status, replanned)

    def _close_step(self, sensed: Sensed, status: int, replanned: bool) -> str | None:
        """Stage 8 (the row) and the end checks after the flight of a step."""
        self._record_sensed(sensed, status, replanned)  # 8.
        if self.handover is not None:
            self.handover.end_step()
        observe_link = getattr(self.strategy, "observe_link", None)  # what the step's link allowed
        if observe_link is not None:
            observe_link(
                sensed.position_m,
                sensed.decision.speed_limit_mps,
                self.last_csi_los,
                self.scenario.mission.dt_s,
            )
        self.t_s += self.scenario.mission.dt_s
        sx, sy = self.city.size_m
        if not (0.0 <= self.p[0] <= sx and 0.0 <= self.p[1] <= sy):
            return "left_area"
        if not bool(self.city.is_free(self.p)):
            return "collision"
        if np.linalg.norm(self.p - self.goal_m) <= self.scenario.mission.goal_tolerance_m:
            return "arrived"
        if self.t_s >= self.scenario.mission.time_limit_s - 1e-9:
            return "time_limit"
        return None

    def act_velocity(self, sensed: Sensed, command_mps: FloatArray) -> tuple[str | None, CommandReport]:
        """Stages 7-8 with a velocity command in place of the MPC's plan.

        The command becomes a plan (:func:`ecaaf.sim.flight.command_plan`: toward the commanded
        velocity at most ``uav.max_accel_mps2``, then held; its vertical and horizontal parts
        capped so that the UAV can brake before the altitude band's and the area's edges), and
        the plan is flown as the MPC's is, under the speed limit in force and
        stop-before-unobserved (:meth:`_fly`). Buildings already mapped do not stop it: a
        command into one is a collision, which the policy must learn to avoid.
        """
        uav = self.scenario.uav
        cmd = np.asarray(command_mps, dtype=np.float64).reshape(3)
        if not np.all(np.isfinite(cmd)):
            raise InputError("velocity command contains NaN or infinity")
        sx, sy = self.city.size_m
        lo = np.array([0.0, 0.0, uav.min_altitude_m])
        hi = np.array([sx, sy, uav.max_altitude_m])
        capped = flight.fence_command(self.p, cmd, lo, hi, uav.max_speed_mps, uav.max_accel_mps2)
        dt = self.scenario.mission.dt_s
        n = max(1, math.ceil(self.scenario.planning.horizon_s / dt - 1e-9))
        pos, vel, acc = flight.command_plan(self.p, self.v, capped, uav.max_accel_mps2, dt, n)
        self.plan = Plan(self.t_s, dt, pos, vel, acc, "command", True, "", math.nan, 0.0, None)
        self._tau_s = 0.0
        if self._unobserved_upper_m is None:
            self._unobserved_upper_m = self.explored.unobserved_upper_m()
        self._fly(sensed.speed_limit_mps, dt, self._unobserved_upper_m)  # 7.
        # The fence's braking is exact in continuous time; a step's discretisation (and an
        # acceleration shared with a horizontal change) can still carry the UAV a few
        # centimetres past a face: the autopilot's geofence holds it there (counted).
        inside = np.clip(self.p, lo, hi)
        fenced = not np.array_equal(inside, self.p)
        if fenced:
            self.v = np.where(inside != self.p, 0.0, self.v)
            self.p = inside
        reason = self._close_step(sensed, SolverStatus.NOT_REPLANNED, False)
        report = CommandReport(
            command_mps=cmd,
            fenced_mps=capped,
            speed_limit_mps=float(sensed.speed_limit_mps),
            unobserved_cap_mps=self._last_stop_cap_mps,
            speed_mps=_norm3(self.v),
            geofence_held=fenced,
        )
        return reason, report

    # -- stages ---------------------------------------------------------------------------------
    def _capture(self, mode: str, frame_rate_hz: float, link: TrueLink, over_known: bool = False) -> None:
        """Render mapping frames at the mode's frame rate, capped by ``mapping_frame_rate_hz``;
        an edge frame's feature message arrives after its drawn latency, or is lost. Over a
        reused map's known space a frame that is due is not captured (counted)."""
        dt = self.scenario.mission.dt_s
        self._frame_credit = min(self._frame_credit + frame_rate_hz * dt, 1.0)
        if self._frame_credit < 1.0 or self.t_s + 1e-9 < self._next_render_s:
            return
        self._frame_credit = 0.0
        self._next_render_s = self.t_s + 1.0 / self.scenario.mission.mapping_frame_rate_hz
        if over_known:
            self.frames.skipped_known += 1
            return
        yaw = self._camera_yaw()
        choose = getattr(self.strategy, "camera_yaw_rad", None)  # active perception (optional hook)
        if choose is not None:
            route = None
            if self.plan is not None:
                k0 = min(int(self._tau_s / self.plan.dt_s), self.plan.position_m.shape[0] - 1)
                route = self.plan.position_m[k0:]
            yaw = float(choose(self.p, self.v, route, yaw))
        self.camera_yaw_rad = yaw
        frame = self.camera.render(self.city, self.p, yaw_rad=yaw)
        processor = self.edge if mode == "edge" else self.onboard
        if mode == "edge":
            self.frames.edge += 1  # offloaded (its reply may be lost, or never come)
        else:
            self.frames.local += 1
        if mode == "edge" and not self.faults.edge_answers():  # a down edge: no reply ever comes
            return
        spike_m = self.faults.pose_noise_m(mode)
        features = processor.process(frame) if spike_m is None else processor.process(frame, spike_m)
        if mode == "edge":
            self._feature_bits = float(features.size_bits)
            delivered_after = self.offload.message_latency_s(
                self._delivery_rng,
                link.uplink_bps,
                link.downlink_bps,
                link.downlink_sinr_db,
                features.size_bits,
                los=bool(link.los[self.serving]),
            )
            if delivered_after is None or not self.faults.downlink_delivers():
                return  # lost on the downlink: the map does not grow
            latency = delivered_after
        else:
            latency = self.offload.local.latency_s
        self._in_flight.append(_InFlight(self.t_s + latency, features, mode == "edge"))

    def _camera_yaw(self) -> float:
        """Look along the velocity; when hovering, along the plan's intended direction, and
        when the plan goes nowhere either, sweep (120 deg per frame) so that a UAV whose plan is
        held back by unobserved space gets to observe it instead of waiting for ever."""
        v = self.v
        if np.hypot(v[0], v[1]) > 0.2:
            return math.atan2(v[1], v[0])
        if self.plan is not None:
            moving = np.hypot(self.plan.velocity_mps[:, 0], self.plan.velocity_mps[:, 1]) > 0.2
            if moving.any():
                w = self.plan.velocity_mps[int(np.argmax(moving))]
                return math.atan2(w[1], w[0])
        if self.t_s == 0.0:
            d = self.goal_m - self.p
            self._scan_yaw_rad = math.atan2(d[1], d[0])
        else:
            self._scan_yaw_rad += 2 * math.pi / 3
        return self._scan_yaw_rad

    def _receive_features(self) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        changed: list[NDArray[np.intp]] = []
        ny = self.city.shape[1]
        while self._in_flight and self._in_flight[0].arrival_s <= self.t_s + 1e-9:
            cx, cy = self.explored.merge(self._in_flight.popleft().features)
            changed.append(cx * ny + cy)
        if not changed:  # nothing merged: the map (and its coverage) is as it was
            empty = np.empty(0, dtype=np.intp)
            return empty, empty
        # the merge is the only writer of the explored map, so its coverage changes only here
        self._coverage = self.explored.coverage()
        self.map_version += 1
        # one merge's cells are already unique and sorted (ExploredMap.merge)
        flat = changed[0] if len(changed) == 1 else np.unique(np.concatenate(changed))
        unobserved = self._unobserved_upper_m
        if unobserved is not None:  # the merge returns every cell whose bounds changed
            lo = self.explored.lower_m.reshape(-1)[flat]
            up = self.explored.upper_m.reshape(-1)[flat]
            unobserved.reshape(-1)[flat] = np.where(lo == up, -np.inf, up)
        return flat // ny, flat % ny

    def _csi_report(self, link: TrueLink, inverted: bool = False) -> bool:
        true_los = bool(link.los[self.serving])
        inferred = bool(self.csi.infer(np.array([true_los]), self._csi_rng)[0]) != inverted
        self.csi_tally.record(true_los, inferred)
        self.strategy.observe_csi(self.p, np.array(inferred))
        return inferred

    def _fly(self, speed_limit_mps: float, dt: float, stop_upper_m: FloatArray | None = None) -> None:
        """Follow the plan's verified path, time-scaled so the speed never exceeds the limit.

        Two limits apply: the *actual* map-update speed limit (paper Sec. IV-B) and "stop before
        the unobserved": the UAV never flies faster than it could brake before the first point
        of its planned path that its map does not prove free (``upper_m`` below the path's
        altitude). The planner treats unknown space as free (optimistic, paper Sec. IV-C); the
        camera looks along the velocity, so cells ahead become known as the UAV approaches and
        the cap lifts. Slowing down happens along the plan's path (plan time advances by
        ``sigma dt``, ``sigma = min(1, v_cap / |v_plan|)``) instead of steering off the
        corridor that the planner verified.
        """
        plan = self.plan
        if self._known_upper_m is not None:  # the flown plan's own known-space limit (module doc)
            known = speed_limit_over_known_mps(
                self._update_limit_mps, self._known_stop_mps(plan), self.scenario.uav.max_speed_mps
            )
            speed_limit_mps = min(speed_limit_mps, known)
        self._limit_in_force_mps = speed_limit_mps
        if plan is None:
            self.v = np.zeros(3)
            return
        self._last_stop_cap_mps = self._stop_before_unobserved_mps(plan, stop_upper_m)
        limit = min(speed_limit_mps, self.scenario.uav.max_speed_mps, self._last_stop_cap_mps)
        pos, vel, acc, dt_plan = plan.position_m, plan.velocity_mps, plan.accel_mps2, plan.dt_s
        _, v_now = flight.plan_state(pos, vel, acc, dt_plan, self._tau_s)
        speed = _norm3(v_now)
        sigma = 1.0 if speed <= limit else limit / speed
        self._tau_s += sigma * dt
        p_new, v_new = flight.plan_state(pos, vel, acc, dt_plan, self._tau_s)
        speed = _norm3(v_new)
        if speed > limit:
            v_new = v_new * (limit / speed)
        self.p, self.v = p_new, v_new

    def _log_progress(self, wall_s: float) -> None:
        log.info(
            "%s: t = %.1f s flown in %.1f s wall (%.1fx real time), %.0f m to the destination",
            self.strategy.name,
            self.t_s,
            wall_s,
            self.t_s / wall_s,
            _norm3(self.goal_m - self.p),
        )

    def _stop_before_unobserved_mps(self, plan: Plan, stop_upper_m: FloatArray | None = None) -> float:
        """The speed from which the UAV can still stop before leaving proven-free space: the
        plan's path sampled 81 times over its horizon from the plan time flown so far, the first
        sample within braking reach that the map does not prove free (``upper_m`` at or above
        its altitude; the UAV's own cell, which its presence proves free, excepted) caps the
        speed with the safety margin kept from it (noisy onboard SLAM can misread a wall's
        outer cells). Compiled: :func:`ecaaf.sim.flight.stop_before_unobserved_mps`."""
        a_max = self.scenario.uav.max_accel_mps2
        v_max = self.scenario.uav.max_speed_mps
        reach_m = v_max * v_max / (2 * a_max) + self.scenario.planning.safety_margin_m + 2 * self.city.cell_m
        size_x, size_y = self.city.size_m
        cap = flight.stop_before_unobserved_mps(
            plan.position_m,
            plan.velocity_mps,
            plan.accel_mps2,
            plan.dt_s,
            self._tau_s,
            reach_m,
            self.scenario.planning.safety_margin_m,
            a_max,
            self.explored.upper_m if stop_upper_m is None else stop_upper_m,
            self.city.cell_m,
            size_x,
            size_y,
        )
        if math.isnan(cap):
            raise InputError("position contains NaN or infinity")
        return float(cap)

    def _record_sensed(self, sensed: Sensed, status: int, replanned: bool) -> None:
        d = sensed.decision
        limit = sensed.speed_limit_mps if self._limit_in_force_mps is None else self._limit_in_force_mps
        self._record(sensed.position_m, sensed.link, d.mode, d.update_rate_hz, limit, status, replanned)

    def _record(
        self,
        p_m: FloatArray,
        link: TrueLink,
        mode: str,
        rate_hz: float,
        limit_mps: float,
        status: int,
        replanned: bool,
    ) -> None:
        self.trace.append(
            t_s=self.t_s,
            x_m=float(p_m[0]),
            y_m=float(p_m[1]),
            z_m=float(p_m[2]),
            vx_mps=float(self.v[0]),
            vy_mps=float(self.v[1]),
            vz_mps=float(self.v[2]),
            serving_bs=self.serving,
            true_state=LOS if link.los[self.serving] else NLOS,
            predicted_state=predicted_state(self.strategy, self.serving, p_m),
            uplink_bps=link.uplink_bps,
            downlink_bps=link.downlink_bps,
            downlink_sinr_db=link.downlink_sinr_db,
            mode=int(ProcessingMode.EDGE if mode == "edge" else ProcessingMode.LOCAL),
            update_rate_hz=float(rate_hz) if math.isfinite(rate_hz) else 0.0,
            speed_limit_mps=float(limit_mps),
            coverage=self._coverage,
            solver_status=int(status),
            fallback=bool(
                replanned and status in (SolverStatus.FALLBACK_SHIFTED, SolverStatus.FALLBACK_BRAKE)
            ),
            camera_yaw_rad=self.camera_yaw_rad,
        )
        if self.handover is not None:
            self._interrupted_rows.append(self.handover.interrupted)
        self.faults.end_step()

    # -- whole mission ---------------------------------------------------------------------------
    def run(self) -> MissionResult:
        reason: str | None = None
        t0 = time.perf_counter()
        report = log.isEnabledFor(logging.INFO)
        next_report = t0 + PROGRESS_EVERY_WALL_S
        # Pre-flight (inside the mission's wall time): the field's one-time costs before take-off.
        self.prepare_s = self.planner.prepare(self.belief, self.p)
        while reason is None:
            reason = self.step()
            if report and (now := time.perf_counter()) >= next_report:
                next_report = now + PROGRESS_EVERY_WALL_S
                self._log_progress(now - t0)
        return self.finish(reason)

    def finish(self, reason: str) -> MissionResult:
        """The mission's result once a step returned the end ``reason``: the trace closed with
        the end state, the reason's text, the solver statistics (and the planner's state when
        the mission did not arrive)."""
        # Close the trace with the end state (a row that starts no step); an unreachable or stalled
        # ending's row is already the last, and the truth has no link outside the area.
        if reason not in ("unreachable", "stalled", "left_area"):
            self.faults.begin_step(self.t_s)
            link = self.faults.truth_link(self.truth.link(self.p))
            d = self.offload.decide(
                link.uplink_bps,
                link.downlink_bps,
                link.downlink_sinr_db,
                self._feature_bits,
                los=bool(link.los[self.serving]),
            )
            d = self.faults.offload_decision(d)
            limit = d.speed_limit_mps
            if self._known_upper_m is not None:
                v_max = self.scenario.uav.max_speed_mps
                limit = speed_limit_over_known_mps(limit, self._known_stop_mps(self.plan), v_max)
            self._record(self.p, link, d.mode, d.update_rate_hz, limit, SolverStatus.NOT_REPLANNED, False)
        text = {
            "arrived": "reached the destination",
            "time_limit": f"time limit {self.scenario.mission.time_limit_s} s reached",
            "collision": "entered a building (a bug: the planner must never allow this)",
            "left_area": f"left the {self.city.size_m[0]:.0f} x {self.city.size_m[1]:.0f} m area "
            "(a bug: the planner must never allow this)",
            "unreachable": self.plan.reason if self.plan is not None else "unreachable",
            "stalled": self.plan.reason if self.plan is not None else "stalled",
        }[reason]
        hist = self.planner.history
        trace = self.trace.freeze()
        flags = self.faults.flags()
        if flags is not None:
            trace = trace.with_column(FAULT_COLUMN, flags)
        if self.handover is not None:
            trace = trace.with_column(INTERRUPTED_COLUMN, np.array(self._interrupted_rows, dtype=np.bool_))
        return MissionResult(
            self.strategy.name,
            trace,
            reason,  # type: ignore[arg-type]
            text,
            SolverStats(
                tuple(s.wall_s for s in hist),
                tuple(s.iterations for s in hist),
                self.planner.fallbacks.get("shifted", 0),
                self.planner.fallbacks.get("brake", 0),
                tuple(self._field_wall_s),
                self.prepare_s,
            ),
            None if reason == "arrived" else self.planner.state(),
            self.faults.log(),
        )


def _norm3(v: FloatArray) -> float:
    """``float(np.linalg.norm(v))`` of a 1-D vector, which numpy computes as ``sqrt(v . v)``
    (same bits), without its per-call dispatch."""
    return math.sqrt(float(v.dot(v)))


def _status_of(plan: Plan) -> SolverStatus:
    return {"mpc": SolverStatus.OK, "shifted": SolverStatus.FALLBACK_SHIFTED}.get(
        plan.source, SolverStatus.FALLBACK_BRAKE
    )


def run_mission(
    scenario: Scenario,
    city: City,
    start_m: FloatArray,
    destination_m: FloatArray,
    strategy: str,
    prior_map: MapState | None = None,
) -> MissionResult:
    """Fly one strategy from start to destination in closed loop (:class:`Mission`).

    Args:
        scenario: the scenario (UAV, radio, vision, offloading, planning and mission settings).
        city: the true city (:func:`ecaaf.world.build_city`).
        start_m: start position (3,) = (x, y, z), m, area frame; must lie in free space.
        destination_m: destination (3,), m.
        strategy: a registered strategy name (``"baseline"``, ``"ecaaf"``, ``"globemap"`` or one
            added with :func:`ecaaf.planning.strategies.register_strategy`).
        prior_map: start from this saved map state of an earlier mission in ``city`` (map
            reuse, :class:`Mission`; :meth:`ecaaf.mapping.mapfile.MapState.load` reads one);
            None = start knowing nothing.

    Returns:
        The :class:`~ecaaf.sim.trace.MissionResult`: the trace (one row per ``mission.dt_s``
        step), the end reason and the solver statistics.
    """
    return Mission(scenario, city, start_m, destination_m, strategy, prior_map).run()
