"""The ``[faults]`` section: faults injected into a mission, to test how it copes with them.

Every fault is off by default (every rate 0): a scenario without ``[faults]`` flies exactly as
before, bit for bit. Each fault lives at one stage of the mission step
(:mod:`ecaaf.sim.mission`) and is drawn once per mission from the scenario seed
(:class:`ecaaf.sim.faults.FaultPlan`):

* **edge-server outage** (offloading): the edge server answers nothing for a window; the UAV
  notices when a call has gone unanswered for ``edge_timeout_s`` and runs onboard SLAM until
  the window ends;
* **downlink loss burst** (offloading): every feature message of a window is lost on the
  downlink (the SINR says nothing of it: congestion, a backhaul gap);
* **uplink capacity drop** (truth link): the uplink carries ``uplink_drop_factor`` of its
  capacity for a window (a co-channel interferer);
* **MPC solver failure** (planner call): a replanning's solve fails with probability
  ``solver_failure_rate``; the planner's fallbacks (shifted plan, braking) take over;
* **pose-noise spike** (vision / edge): the SLAM's pose error has ``pose_spike_sigma_m``
  (1-sigma) for a window, reported with its features as SLAM reports its covariance;
* **wrong CSI verdict** (CSI): the BS's LoS/NLoS verdict at a replanning is inverted with
  probability ``csi_error_rate``.

Windowed faults start as a Poisson process (rate per minute of flight) and last a fixed time;
windows that overlap merge into one.
"""

from __future__ import annotations

from pydantic import Field

from ecaaf.config._base import Section

#: The fault kinds, in the order of their bit in the trace's ``faults`` column (bit k = 1 << k).
FAULT_KINDS: tuple[str, ...] = (
    "edge_outage",
    "downlink_burst",
    "uplink_drop",
    "solver_failure",
    "pose_spike",
    "csi_error",
)

#: The windowed kinds and the names of their (rate, duration) fields.
WINDOWED_FAULTS: dict[str, tuple[str, str]] = {
    "edge_outage": ("edge_outage_per_min", "edge_outage_duration_s"),
    "downlink_burst": ("downlink_burst_per_min", "downlink_burst_duration_s"),
    "uplink_drop": ("uplink_drop_per_min", "uplink_drop_duration_s"),
    "pose_spike": ("pose_spike_per_min", "pose_spike_duration_s"),
}
#: The per-replanning kinds and the names of their probability fields.
PER_REPLAN_FAULTS: dict[str, str] = {
    "solver_failure": "solver_failure_rate",
    "csi_error": "csi_error_rate",
}

_OFF = "0 = off (default: no fault, the mission as without this section)"


class FaultsConfig(Section):
    edge_outage_per_min: float = Field(
        0.0, ge=0, le=60, description=f"Edge-server outages starting per minute of flight, 1/min; {_OFF}."
    )
    edge_outage_duration_s: float = Field(
        10.0,
        gt=0,
        le=3600,
        description="Length of an edge-server outage, s (assumed: a restart of the edge service, 10 s).",
    )
    edge_timeout_s: float = Field(
        1.0,
        gt=0,
        le=60,
        description=(
            "How long an unanswered edge call waits before the UAV declares the edge down and runs"
            " onboard SLAM, s (design choice: 1 s, above the longest a delivered reply takes at the"
            " defaults: the edge wins only with an uplink transfer under 1/6 s, plus at most the"
            " 0.4 s downlink deadline)."
        ),
    )
    downlink_burst_per_min: float = Field(
        0.0, ge=0, le=60, description=f"Downlink loss bursts starting per minute of flight, 1/min; {_OFF}."
    )
    downlink_burst_duration_s: float = Field(
        2.0,
        gt=0,
        le=3600,
        description="Length of a downlink loss burst, s (assumed: 2 s, four mapping frames at 2 Hz).",
    )
    uplink_drop_per_min: float = Field(
        0.0, ge=0, le=60, description=f"Uplink capacity drops starting per minute of flight, 1/min; {_OFF}."
    )
    uplink_drop_duration_s: float = Field(
        5.0, gt=0, le=3600, description="Length of an uplink capacity drop, s (assumed: 5 s)."
    )
    uplink_drop_factor: float = Field(
        0.1,
        ge=0,
        lt=1,
        description=(
            "Share of its capacity the uplink keeps during a drop (assumed: 0.1, a strong co-channel"
            " interferer; 0 = no uplink at all)."
        ),
    )
    solver_failure_rate: float = Field(
        0.0, ge=0, le=1, description=f"Probability that a replanning's MPC solve fails; {_OFF}."
    )
    pose_spike_per_min: float = Field(
        0.0, ge=0, le=60, description=f"SLAM pose-noise spikes starting per minute of flight, 1/min; {_OFF}."
    )
    pose_spike_duration_s: float = Field(
        2.0,
        gt=0,
        le=3600,
        description="Length of a pose-noise spike, s (assumed: 2 s, a short loss of visual tracking).",
    )
    pose_spike_sigma_m: float = Field(
        2.0,
        gt=0,
        le=50,
        description=(
            "SLAM pose error during a spike (1-sigma), m (assumed: 2 m, four times the onboard"
            " SLAM's 0.5 m); a spike never lowers the configured noise."
        ),
    )
    csi_error_rate: float = Field(
        0.0,
        ge=0,
        le=1,
        description=f"Probability that a CSI LoS/NLoS verdict is inverted (on top of CSI's own errors); {_OFF}.",
    )

    @property
    def enabled(self) -> bool:
        """Whether any fault can occur (a rate above 0)."""
        rates = [getattr(self, r) for r, _ in WINDOWED_FAULTS.values()]
        rates += [getattr(self, p) for p in PER_REPLAN_FAULTS.values()]
        return any(r > 0 for r in rates)
