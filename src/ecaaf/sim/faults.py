"""Faults injected into a mission (the scenario's ``[faults]``, :mod:`ecaaf.config.faults`).

:class:`FaultPlan` is drawn once per mission from the scenario seed, before take-off: the
windows of each windowed fault over the mission's time limit and, per replanning, whether the
solver fails and whether the CSI verdict is inverted. Every kind has its own stream
``scenario.rng("faults", kind)``, shared by the strategies (the same world events for every
strategy of a test, so that their comparison stays paired), and none is drawn when its rate
is 0. :class:`FaultInjector` is what the mission loop (:mod:`ecaaf.sim.mission`) asks at the
stage where each fault lives; with no fault enabled it hands every value back unchanged and the
mission is the one without faults, bit for bit.

The edge-server outage: a frame sent to the edge while it is down is never answered (its
features are lost); when a call has gone unanswered for ``edge_timeout_s`` the UAV declares the
edge down and runs onboard SLAM, at the onboard rate and speed limit, until the window ends
(the edge's heartbeat tells the UAV it is back). Until the timeout the UAV flies on the edge's
speed limit with a map that no longer grows: the speed cap "stop before the unobserved" of the
flight stage is what keeps it safe then.

:class:`FaultLog` (in the :class:`~ecaaf.sim.trace.MissionResult`) lists the onset of every
fault that took effect, by kind; the trace's ``faults`` column (present only when a fault is
enabled) has bit ``1 << k`` set on the rows where fault ``FAULT_KINDS[k]`` was active.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ecaaf.config import FAULT_KINDS, FaultsConfig, Scenario
from ecaaf.config.faults import PER_REPLAN_FAULTS, WINDOWED_FAULTS
from ecaaf.offload.model import ModeDecision, speed_limit_mps
from ecaaf.sim.truth import TrueLink

#: Bit of each kind in the trace's ``faults`` column.
FAULT_BITS: dict[str, int] = {kind: 1 << k for k, kind in enumerate(FAULT_KINDS)}
#: Trace column of the fault flags and its dtype (only in traces of missions with faults enabled).
FAULT_COLUMN = "faults"


@dataclass(frozen=True, eq=False)
class FaultWindows:
    """Disjoint, sorted time windows ``[start_s[i], end_s[i])`` of one windowed fault, s."""

    start_s: NDArray[np.float64]
    end_s: NDArray[np.float64]

    @classmethod
    def draw(
        cls, rng: np.random.Generator, per_min: float, duration_s: float, horizon_s: float
    ) -> FaultWindows:
        """Onsets of a Poisson process of ``per_min`` per minute over ``[0, horizon_s)`` (the
        count, then the onsets uniform given the count), each lasting ``duration_s``; windows
        that overlap merge."""
        if per_min <= 0:
            return cls.empty()
        n = int(rng.poisson(per_min * horizon_s / 60.0))
        starts = np.sort(rng.uniform(0.0, horizon_s, size=n))
        merged_s: list[float] = []
        merged_e: list[float] = []
        for s in starts:
            e = float(s) + duration_s
            if merged_e and s <= merged_e[-1]:
                merged_e[-1] = max(merged_e[-1], e)
            else:
                merged_s.append(float(s))
                merged_e.append(e)
        return cls(np.array(merged_s, dtype=np.float64), np.array(merged_e, dtype=np.float64))

    @classmethod
    def empty(cls) -> FaultWindows:
        return cls(np.empty(0, dtype=np.float64), np.empty(0, dtype=np.float64))

    def __len__(self) -> int:
        return int(self.start_s.size)

    def index_at(self, t_s: float) -> int:
        """The window that holds ``t_s``, or -1."""
        if self.start_s.size == 0:
            return -1
        i = int(np.searchsorted(self.start_s, t_s, side="right")) - 1
        return i if i >= 0 and t_s < self.end_s[i] else -1


@dataclass(frozen=True, eq=False)
class FaultPlan:
    """Every fault of one mission, drawn before take-off (module doc)."""

    config: FaultsConfig
    windows: dict[str, FaultWindows]
    #: per kind of :data:`~ecaaf.config.faults.PER_REPLAN_FAULTS`: the fault at replanning k
    per_replan: dict[str, NDArray[np.bool_]]

    @classmethod
    def draw(cls, scenario: Scenario) -> FaultPlan:
        cfg = scenario.faults
        horizon_s = scenario.mission.time_limit_s
        windows = {
            kind: FaultWindows.draw(
                scenario.rng("faults", kind), getattr(cfg, rate), getattr(cfg, duration), horizon_s
            )
            if getattr(cfg, rate) > 0
            else FaultWindows.empty()
            for kind, (rate, duration) in WINDOWED_FAULTS.items()
        }
        # replannings happen every replan_period_s from t = 0 while t < time_limit_s
        n_replans = math.ceil(horizon_s / scenario.planning.replan_period_s) + 1
        per_replan = {
            kind: scenario.rng("faults", kind).random(n_replans) < getattr(cfg, prob)
            if getattr(cfg, prob) > 0
            else np.zeros(n_replans, dtype=bool)
            for kind, prob in PER_REPLAN_FAULTS.items()
        }
        return cls(cfg, windows, per_replan)


@dataclass(frozen=True)
class FaultLog:
    """The faults that took effect in one mission.

    ``onsets_s``: per kind (:data:`~ecaaf.config.FAULT_KINDS`), the mission time of each fault's
    onset (a window's start, or the replanning it hit), s. ``messages_lost``: feature messages
    lost to faults (unanswered by a down edge, or in a downlink burst). ``edge_timeouts``: edge
    outages the UAV detected by the timeout (and flew onboard through).
    """

    onsets_s: dict[str, tuple[float, ...]] = field(default_factory=dict)
    messages_lost: int = 0
    edge_timeouts: int = 0

    def count(self, kind: str) -> int:
        return len(self.onsets_s.get(kind, ()))

    @property
    def total(self) -> int:
        return sum(len(v) for v in self.onsets_s.values())


@dataclass(frozen=True)
class ReplanFaults:
    """The faults of one replanning."""

    solver_failure: bool = False
    csi_error: bool = False


class FaultInjector:
    """The mission's view of its :class:`FaultPlan`, stage by stage (module doc).

    Per step the mission calls :meth:`begin_step`, then the stage hooks, then :meth:`end_step`
    once its trace row is recorded. With no fault enabled every hook returns its input.
    """

    def __init__(self, scenario: Scenario) -> None:
        self.config = scenario.faults
        self.enabled = self.config.enabled
        self.plan = FaultPlan.draw(scenario) if self.enabled else None
        self._vision = scenario.vision
        self._uav = scenario.uav
        self._t_s = 0.0
        self._active: dict[str, int] = {}  # windowed kind -> index of the window holding now
        self._seen: dict[str, set[int]] = {k: set() for k in WINDOWED_FAULTS}
        self._onsets: dict[str, list[float]] = {k: [] for k in FAULT_KINDS}
        self._flags = 0
        self._rows: list[int] = []
        self._replans = 0
        self._unanswered_since_s: float | None = None  # first unanswered edge call of this outage
        self._declared_down = False
        self.messages_lost = 0
        self.edge_timeouts = 0

    # -- per step --------------------------------------------------------------------------------
    def begin_step(self, t_s: float) -> None:
        """Which windows hold the step at ``t_s`` (their onsets are recorded the first time)."""
        if self.plan is None:
            return
        self._t_s, self._flags = t_s, 0
        for kind, windows in self.plan.windows.items():
            i = windows.index_at(t_s)
            if i < 0:
                self._active.pop(kind, None)
                continue
            self._active[kind] = i
            self._flags |= FAULT_BITS[kind]
            if i not in self._seen[kind]:
                self._seen[kind].add(i)
                self._onsets[kind].append(float(windows.start_s[i]))
        if "edge_outage" not in self._active:  # the edge is up (again): a fresh start
            self._unanswered_since_s, self._declared_down = None, False

    def end_step(self) -> None:
        """The step's flags go with its trace row."""
        if self.plan is not None:
            self._rows.append(self._flags)

    # -- 1. truth --------------------------------------------------------------------------------
    def truth_link(self, link: TrueLink) -> TrueLink:
        """An uplink capacity drop cuts what the uplink carries."""
        if "uplink_drop" not in self._active:
            return link
        return dataclasses.replace(link, uplink_bps=link.uplink_bps * self.config.uplink_drop_factor)

    # -- 2. offloading decision -----------------------------------------------------------------
    def offload_decision(self, decision: ModeDecision) -> ModeDecision:
        """Onboard SLAM once an edge outage has been detected by the timeout."""
        since = self._unanswered_since_s
        if since is None or self._t_s + 1e-9 < since + self.config.edge_timeout_s:
            return decision
        if not self._declared_down:
            self._declared_down = True
            self.edge_timeouts += 1
        if decision.mode != "edge":
            return decision
        local = decision.local
        v = speed_limit_mps(local.update_rate_hz, self._vision.frames_per_m, self._uav.max_speed_mps)
        return ModeDecision("local", local.update_rate_hz, v, decision.edge, local)

    # -- 3. capture ------------------------------------------------------------------------------
    def edge_answers(self) -> bool:
        """Whether the edge answers a frame sent now (no: a down edge; the timeout starts)."""
        if "edge_outage" not in self._active:
            return True
        if self._unanswered_since_s is None:
            self._unanswered_since_s = self._t_s
        self.messages_lost += 1
        return False

    def downlink_delivers(self) -> bool:
        """Whether a feature message sent now survives the downlink (no: a loss burst)."""
        if "downlink_burst" not in self._active:
            return True
        self.messages_lost += 1
        return False

    def pose_noise_m(self, mode: str) -> float | None:
        """The pose noise (1-sigma, m) of a frame processed now by the ``mode`` SLAM (``"edge"``
        or ``"local"``): a spike's, when one holds and is larger than the configured noise;
        None = the configured one."""
        if "pose_spike" not in self._active:
            return None
        v = self._vision
        configured_m = v.pose_noise_m if mode == "edge" else v.local_pose_noise_m
        return self.config.pose_spike_sigma_m if self.config.pose_spike_sigma_m > configured_m else None

    # -- 5.-6. CSI and replanning ------------------------------------------------------------------
    def replanning(self) -> ReplanFaults:
        """The faults of this replanning (the k-th of the mission)."""
        if self.plan is None:
            return ReplanFaults()
        k = self._replans
        self._replans += 1
        hit = {
            kind: bool(draws[k]) if k < draws.size else False for kind, draws in self.plan.per_replan.items()
        }
        for kind, on in hit.items():
            if on:
                self._flags |= FAULT_BITS[kind]
                self._onsets[kind].append(self._t_s)
        return ReplanFaults(solver_failure=hit["solver_failure"], csi_error=hit["csi_error"])

    # -- results ---------------------------------------------------------------------------------
    def flags(self) -> NDArray[np.int16] | None:
        """The ``faults`` column of the trace rows so far (None with no fault enabled)."""
        if self.plan is None:
            return None
        return np.array(self._rows, dtype=np.int16)

    def log(self) -> FaultLog | None:
        """What took effect (None with no fault enabled)."""
        if self.plan is None:
            return None
        return FaultLog(
            {k: tuple(v) for k, v in self._onsets.items()}, self.messages_lost, self.edge_timeouts
        )
