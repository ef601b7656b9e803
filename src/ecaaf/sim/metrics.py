"""Per-mission metrics from a trace (paper Sec. V: distance, duration, uplink, NLoS ratio).

Convention (zero-order hold): row k of the trace holds over the step [t_k, t_{k+1}); the step's
length is |p_{k+1} - p_k| and its link state, uplink capacity, processing mode and velocity are
those of row k. The last row closes the mission and starts no step.

* ``nlos_distance_ratio_pct`` — the paper's definition: path length flown while the *true*
  link to the serving BS is NLoS, over the total path length, in %. 0 when no path was flown.
* ``mean_uplink_mbps`` — time average of the uplink capacity; the row's value when the trace has
  a single row (no step).
* with handover (the trace has the ``handover_interrupted`` column, ``[handover] mode = "a3"``):
  ``handovers`` (changes of ``serving_bs`` from row to row), ``ping_pongs`` (handovers back to
  the previous BS after a stay shorter than :data:`PING_PONG_STAY_S`), ``interruption_s`` (time
  of the steps in an interruption) and ``serving_time_s`` (time per serving BS, keyed by its
  index); absent otherwise, so the records of fixed-BS missions are unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Any

import numpy as np

from ecaaf.errors import InputError
from ecaaf.sim.energy import DEFAULT_ROTARY_WING, RotaryWingParams, mission_energy_j
from ecaaf.sim.trace import END_REASONS, INTERRUPTED_COLUMN, MissionResult

if TYPE_CHECKING:
    from ecaaf.sim.safety import MissionSafety
    from ecaaf.world.city import City

NLOS_CODE = 2  # ecaaf.geometry.los.NLOS
LOCAL_MODE_CODE = 1  # ecaaf.sim.trace.ProcessingMode.LOCAL

#: A handover back to the previous cell after less than this stay is a ping-pong, s (the
#: minimum time of stay of 3GPP TR 36.839's mobility study; not checked in the primary document).
PING_PONG_STAY_S = 1.0

#: Metric fields that are numbers (the tidy campaign table's columns, in order).
NUMERIC_METRICS: tuple[str, ...] = (
    "distance_m",
    "duration_s",
    "mean_uplink_mbps",
    "nlos_distance_ratio_pct",
    "nlos_duration_s",
    "local_mode_share_pct",
    "fallbacks",
    "collisions",
    "energy_j",
    "arrived",
)


@dataclass(frozen=True)
class MissionMetrics:
    """One strategy's mission, summarised."""

    strategy: str
    end_reason: str
    arrived: bool
    distance_m: float
    duration_s: float
    mean_uplink_mbps: float
    nlos_distance_ratio_pct: float
    nlos_duration_s: float
    local_mode_share_pct: float
    fallbacks: int
    collisions: int
    energy_j: float
    #: Wall-clock seconds the mission took, where its runner timed it: a measurement of the
    #: machine, not a result (it varies run to run), so it stays out of the record (``to_dict``,
    #: ``from_dict``) and of equality. The campaign files it under ``timing/``.
    wall_s: float | None = field(default=None, compare=False, metadata={"record": False})
    #: The mission's safety figures (:func:`ecaaf.sim.safety.compute_safety`), where its runner
    #: computed them (the campaign's does): the campaign files them in their own block of the
    #: record, so they stay out of ``to_dict``/``from_dict`` and of equality.
    safety: MissionSafety | None = field(default=None, compare=False, metadata={"record": False})
    #: The planner's state at its last replanning step when the mission did not arrive
    #: (:meth:`ecaaf.planning.planner.PlannerState.to_dict`), so that a stall can be read from
    #: the record; in the record only when set (the records of arrived missions are unchanged).
    planner_state: dict[str, Any] | None = field(default=None, metadata={"record": "when set"})
    #: Handover figures (module docstring), set only for missions flown with handover.
    handovers: int | None = field(default=None, metadata={"record": "when set"})
    ping_pongs: int | None = field(default=None, metadata={"record": "when set"})
    interruption_s: float | None = field(default=None, metadata={"record": "when set"})
    serving_time_s: dict[str, float] | None = field(default=None, metadata={"record": "when set"})

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready values (floats stay exact: ``json`` writes their round-trip repr)."""
        out: dict[str, Any] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            rec = f.metadata.get("record", True)
            if rec is False or (rec == "when set" and v is None):
                continue
            if f.name == "planner_state":
                out[f.name] = dict(v)
                continue
            if f.name == "serving_time_s":
                out[f.name] = {str(k): float(t) for k, t in v.items()}
                continue
            # Coerce numpy scalars a runner may have passed in: json cannot write np.int64.
            out[f.name] = v if isinstance(v, str) else _PY_TYPES[f.name](v)
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> MissionMetrics:
        names = {f.name for f in fields(cls) if f.metadata.get("record", True) is True}
        optional = {f.name for f in fields(cls) if f.metadata.get("record", True) == "when set"}
        if not names <= set(data) <= names | optional:
            raise InputError(f"metrics record has fields {sorted(data)}, expected {sorted(names)}")
        m = cls(**data)
        if m.end_reason not in END_REASONS:
            raise InputError(f"metrics record has unknown end_reason {m.end_reason!r}")
        return m


_PY_TYPES: dict[str, type] = {
    "arrived": bool,
    "fallbacks": int,
    "collisions": int,
    "handovers": int,
    "ping_pongs": int,
    "interruption_s": float,
    **{
        name: float
        for name in (
            "distance_m",
            "duration_s",
            "mean_uplink_mbps",
            "nlos_distance_ratio_pct",
            "nlos_duration_s",
            "local_mode_share_pct",
            "energy_j",
        )
    },
}


def compute_metrics(
    result: MissionResult,
    city: City | None = None,
    energy_params: RotaryWingParams = DEFAULT_ROTARY_WING,
) -> MissionMetrics:
    """Metrics of one mission (paper Sec. V-B: distance, duration, mean uplink, NLoS share).

    ``collisions`` counts trace rows whose position is not in free space of ``city`` (when
    given), and is at least 1 when the mission ended with ``"collision"``.

    Args:
        result: the mission's result (:func:`ecaaf.sim.mission.run_mission`).
        city: the true city, to count collisions; None = only the end reason counts.
        energy_params: the rotary-wing propulsion model of the energy estimate.

    Returns:
        The :class:`MissionMetrics`: ``distance_m`` (m), ``duration_s`` (s),
        ``mean_uplink_mbps`` (Mbit/s, time-weighted), ``nlos_distance_ratio_pct`` (% of the
        distance flown in NLoS of the serving BS), ``nlos_duration_s`` (s),
        ``local_mode_share_pct`` (% of the time on onboard SLAM), ``energy_j`` (J), counts.
    """
    tr = result.trace
    n = len(tr)
    if n == 0:
        raise InputError(f"mission of strategy {result.strategy!r} has an empty trace")
    t = tr["t_s"]
    dt = np.diff(t)
    if np.any(dt <= 0) or not np.all(np.isfinite(t)):
        raise InputError(f"trace of strategy {result.strategy!r}: t_s must be finite and increasing")
    pos = tr.positions_m
    step_m = np.linalg.norm(np.diff(pos, axis=0), axis=1)
    distance_m = float(np.sum(step_m))
    duration_s = float(t[-1] - t[0])

    nlos = tr["true_state"][:-1] == NLOS_CODE
    nlos_m = float(np.sum(step_m[nlos]))
    ratio = 100.0 * nlos_m / distance_m if distance_m > 0 else 0.0
    if n == 1:
        mean_uplink_bps = float(tr["uplink_bps"][0])
        local_share = 100.0 * float(tr["mode"][0] == LOCAL_MODE_CODE)
    else:
        mean_uplink_bps = float(np.sum(tr["uplink_bps"][:-1] * dt) / duration_s)
        local_share = 100.0 * float(np.sum(dt[tr["mode"][:-1] == LOCAL_MODE_CODE])) / duration_s

    inside = 0
    if city is not None:
        inside = int(np.count_nonzero(~city.is_free(pos)))
    collisions = max(inside, int(result.end_reason == "collision"))
    handover: dict[str, Any] = {}
    if INTERRUPTED_COLUMN in tr.names:
        serving = tr["serving_bs"]
        at = np.flatnonzero(np.diff(serving)) + 1  # the rows where a new BS serves
        back = (serving[at[1:]] == serving[at[:-1] - 1]) & (t[at[1:]] - t[at[:-1]] < PING_PONG_STAY_S - 1e-9)
        handover = {
            "handovers": int(at.size),
            "ping_pongs": int(np.count_nonzero(back)),
            "interruption_s": float(np.sum(dt[tr[INTERRUPTED_COLUMN][:-1]])),
            "serving_time_s": {str(int(b)): float(np.sum(dt[serving[:-1] == b])) for b in np.unique(serving)},
        }
    return MissionMetrics(
        strategy=result.strategy,
        end_reason=result.end_reason,
        arrived=result.arrived,
        distance_m=distance_m,
        duration_s=duration_s,
        mean_uplink_mbps=mean_uplink_bps / 1e6,
        nlos_distance_ratio_pct=ratio,
        nlos_duration_s=float(np.sum(dt[nlos])),
        local_mode_share_pct=local_share,
        fallbacks=int(np.count_nonzero(tr["fallback"])),
        collisions=collisions,
        energy_j=mission_energy_j(tr, energy_params),
        planner_state=None if result.planner_state is None else result.planner_state.to_dict(),
        **handover,
    )
