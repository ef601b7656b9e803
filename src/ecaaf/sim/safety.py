"""Per-mission safety figures from a trace, measured on the true city (the campaign's audit).

Row convention as in :mod:`ecaaf.sim.metrics`: every row's position counts (clearance,
altitude, collisions); the velocity and the speed limit of a row hold over the step it starts,
so the last row (which starts none) is left out of the speed and step counts.

* ``min_clearance_m``: the smallest distance of a trace position to a building of the true city
  (:func:`ecaaf.geometry.building_distance.building_distance_m`); None when the city has none;
* ``min_altitude_m`` / ``max_altitude_m``; ``altitude_violations``: rows outside
  ``[uav.min_altitude_m, uav.max_altitude_m]`` by more than :data:`ALTITUDE_TOL_M`;
* ``max_speed_excess_mps``: the largest ``|v| - limit`` over the steps (the limit in force is
  the trace's ``speed_limit_mps``, itself capped by ``uav.max_speed_mps``; negative: always
  below it); ``overspeed_steps``: steps above the limit by more than :data:`SPEED_TOL_MPS`;
* ``collisions``: rows inside a building (at least 1 for a mission that ended in one);
* ``steps_shifted`` / ``steps_brake``: steps flown on a fallback plan (the planner's shifted
  previous plan, its braking plan) from the replanning that chose it to the next one;
  ``steps_onboard``: steps on onboard SLAM (the offloading fallback);
* ``faults``: per fault kind that took effect, ``injected`` (onsets), ``survived`` (those after
  whose onset no row or step broke a safety invariant: collision, altitude, speed) and ``steps``
  (steps it was active); ``messages_lost`` and ``edge_timeouts`` of :class:`~ecaaf.sim.faults.FaultLog`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ecaaf.config import FAULT_KINDS, UavConfig
from ecaaf.errors import InputError
from ecaaf.geometry.building_distance import building_distance_m
from ecaaf.planning.trajectory import BOUND_TOL
from ecaaf.sim.faults import FAULT_BITS, FAULT_COLUMN
from ecaaf.sim.trace import MissionResult, SolverStatus

if TYPE_CHECKING:
    from ecaaf.world.city import City

#: Speed above the limit in force that counts as a violation, m/s (floating-point rounding of
#: the flight stage's rescaling ``v * (limit / |v|)`` is ~1e-15 relative).
SPEED_TOL_MPS = 1e-6
#: Altitude outside the bounds that counts as a violation, m: the planner's bound tolerance
#: (:data:`ecaaf.planning.trajectory.BOUND_TOL`, the solvers' constraint tolerance with room).
ALTITUDE_TOL_M = BOUND_TOL

_LOCAL_MODE = 1  # ecaaf.sim.trace.ProcessingMode.LOCAL


@dataclass(frozen=True)
class FaultTally:
    """One fault kind in one mission (module doc)."""

    injected: int = 0
    survived: int = 0
    steps: int = 0


@dataclass(frozen=True)
class MissionSafety:
    """The safety figures of one mission (module doc); ``to_dict``/``from_dict`` for records."""

    min_clearance_m: float | None
    min_altitude_m: float
    max_altitude_m: float
    altitude_violations: int
    max_speed_excess_mps: float
    overspeed_steps: int
    collisions: int
    steps: int
    steps_shifted: int
    steps_brake: int
    steps_onboard: int
    faults: dict[str, FaultTally] = field(default_factory=dict)
    messages_lost: int = 0
    edge_timeouts: int = 0

    @property
    def violations(self) -> int:
        """Rows and steps that broke an invariant (collision, altitude, speed)."""
        return self.collisions + self.altitude_violations + self.overspeed_steps

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["faults"] = {k: asdict(v) for k, v in self.faults.items()}
        return out

    @classmethod
    def from_dict(cls, data: Any) -> MissionSafety:
        """A record's safety block back; :class:`InputError` naming what is wrong."""
        if not isinstance(data, dict):
            raise InputError(f"safety figures are a {type(data).__name__}, not an object")
        names = {f.name for f in fields(cls)}
        if set(data) != names:
            raise InputError(f"safety figures have fields {sorted(data)}, expected {sorted(names)}")
        for f in fields(cls):
            v = data[f.name]
            if f.name == "faults":
                continue
            if f.name == "min_clearance_m" and v is None:
                continue
            want = float if f.type in ("float", "float | None") else int
            ok = isinstance(v, want) and not isinstance(v, bool) and (want is int or math.isfinite(v))
            if not ok:
                raise InputError(f"safety figure {f.name} is {v!r}, not a finite {want.__name__}")
        tallies = data["faults"]
        if not isinstance(tallies, dict) or not set(tallies) <= set(FAULT_KINDS):
            raise InputError(
                f"safety figure faults must map fault kinds ({', '.join(FAULT_KINDS)}) to tallies"
            )
        faults: dict[str, FaultTally] = {}
        for kind, t in tallies.items():
            if not isinstance(t, dict) or set(t) != {"injected", "survived", "steps"}:
                raise InputError(f"safety figure faults.{kind} must hold injected, survived and steps")
            if not all(type(t[k]) is int and t[k] >= 0 for k in t) or t["survived"] > t["injected"]:
                raise InputError(f"safety figure faults.{kind} = {t!r} is not a tally")
            faults[kind] = FaultTally(**t)
        return cls(**{**data, "faults": faults})


def _steps_on(status: NDArray[np.int8]) -> NDArray[np.int8]:
    """Each step's plan source: the status of the last replanning at or before it (forward fill of
    ``solver_status`` over the not-replanned rows; NOT_REPLANNED before the first replanning)."""
    replanned = status != SolverStatus.NOT_REPLANNED
    last = np.maximum.accumulate(np.where(replanned, np.arange(status.size), -1))
    out = np.full(status.size, SolverStatus.NOT_REPLANNED, dtype=np.int8)
    known = last >= 0
    out[known] = status[last[known]]
    return out


def compute_safety(result: MissionResult, city: City, uav: UavConfig) -> MissionSafety:
    """The safety figures of one mission (module doc), on the true ``city`` with ``uav``'s
    altitude bounds."""
    tr = result.trace
    n = len(tr)
    if n == 0:
        raise InputError(f"mission of strategy {result.strategy!r} has an empty trace")
    pos = tr.positions_m
    t = tr["t_s"]
    steps = max(n - 1, 1)  # rows that start a step (a single row counts as one, as in the metrics)
    dist = building_distance_m(city.heights_m, city.cell_m, pos)
    clearance = float(dist.min())
    z = pos[:, 2]
    bad_alt = (z < uav.min_altitude_m - ALTITUDE_TOL_M) | (z > uav.max_altitude_m + ALTITUDE_TOL_M)
    inside = ~city.is_free(pos)
    speed = np.linalg.norm(tr.velocities_mps, axis=1)[:steps]
    excess = speed - tr["speed_limit_mps"][:steps]
    over = np.zeros(n, dtype=bool)
    over[:steps] = excess > SPEED_TOL_MPS
    bad = bad_alt | inside | over
    if result.end_reason == "collision":
        bad[-1] = True
    source = _steps_on(tr["solver_status"])[:steps]
    faults: dict[str, FaultTally] = {}
    log = result.faults
    if log is not None:
        flags = tr[FAULT_COLUMN][:steps] if FAULT_COLUMN in tr.names else np.zeros(steps, dtype=np.int16)
        last_bad = float(t[np.flatnonzero(bad)[-1]]) if bad.any() else -math.inf
        for kind in FAULT_KINDS:
            onsets = log.onsets_s.get(kind, ())
            active = int(np.count_nonzero(flags & FAULT_BITS[kind]))
            if not onsets and not active:
                continue
            survived = sum(1 for o in onsets if o > last_bad)
            faults[kind] = FaultTally(len(onsets), survived, active)
    return MissionSafety(
        min_clearance_m=clearance if math.isfinite(clearance) else None,
        min_altitude_m=float(z.min()),
        max_altitude_m=float(z.max()),
        altitude_violations=int(np.count_nonzero(bad_alt)),
        max_speed_excess_mps=float(excess.max()),
        overspeed_steps=int(np.count_nonzero(over)),
        collisions=max(int(np.count_nonzero(inside)), int(result.end_reason == "collision")),
        steps=steps,
        steps_shifted=int(np.count_nonzero(source == SolverStatus.FALLBACK_SHIFTED)),
        steps_brake=int(np.count_nonzero(source == SolverStatus.FALLBACK_BRAKE)),
        steps_onboard=int(np.count_nonzero(tr["mode"][:steps] == _LOCAL_MODE)),
        faults=faults,
        messages_lost=log.messages_lost if log is not None else 0,
        edge_timeouts=log.edge_timeouts if log is not None else 0,
    )
