"""Per-step mission trace: cheap row appends during a mission, numpy columns afterwards.

Each row is the state at time ``t_s`` of one simulation step. Metrics (``ecaaf.sim.metrics``)
treat a row as holding over the step that follows it (zero-order hold), so the last row ends
the mission and contributes no interval.

Code columns (int8):

* ``true_state`` / ``predicted_state``: link-state codes of ``ecaaf.geometry.los``
  (0 LoS, 1 assumed LoS — predictions only, 2 NLoS).
* ``mode``: 0 edge (offloaded SLAM), 1 local (onboard SLAM).
* ``solver_status``: :class:`SolverStatus` — 0 ok, 1 fallback-shifted (previous plan shifted
  by one stage), 2 fallback-brake (emergency braking plan), 3 not replanned this step.

``camera_yaw_rad``: the mapping camera's heading over the step (the heading of the last frame
rendered, atan2 in the area frame: 0 = +x, pi/2 = +y).

Optional columns (:data:`OPTIONAL_TRACE_COLUMNS`), present only in the traces of missions that
have them, after the others:

* ``faults`` (int16): the faults active at the step, bit ``1 << k`` for
  ``ecaaf.config.FAULT_KINDS[k]`` (:mod:`ecaaf.sim.faults`); only with a fault enabled, so that
  a mission without faults writes the trace it always wrote.
* ``handover_interrupted`` (bool): the step lies in a handover interruption (no offloading,
  :mod:`ecaaf.sim.handover`); only with ``[handover] mode = "a3"``. The serving BS of every
  row is the ``serving_bs`` column (constant in mode ``"fixed"``).

Traces are written atomically as CSV (the default, always available) or, when asked for, as
Parquet (needs ``pyarrow``, the ``parquet`` extra); :func:`read_trace` reads either back into the
same columns and dtypes. The format is always the caller's choice, never the installation's.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from enum import IntEnum
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import NDArray

from ecaaf.errors import InputError
from ecaaf.io import atomic_write_bytes

if TYPE_CHECKING:
    from ecaaf.planning.planner import PlannerState
    from ecaaf.sim.faults import FaultLog

#: Column name -> numpy dtype, in file order.
TRACE_COLUMNS: dict[str, np.dtype[Any]] = {
    "t_s": np.dtype(np.float64),
    "x_m": np.dtype(np.float64),
    "y_m": np.dtype(np.float64),
    "z_m": np.dtype(np.float64),
    "vx_mps": np.dtype(np.float64),
    "vy_mps": np.dtype(np.float64),
    "vz_mps": np.dtype(np.float64),
    "serving_bs": np.dtype(np.int64),
    "true_state": np.dtype(np.int8),
    "predicted_state": np.dtype(np.int8),
    "uplink_bps": np.dtype(np.float64),
    "downlink_bps": np.dtype(np.float64),
    "downlink_sinr_db": np.dtype(np.float64),
    "mode": np.dtype(np.int8),
    "update_rate_hz": np.dtype(np.float64),
    "speed_limit_mps": np.dtype(np.float64),
    "coverage": np.dtype(np.float64),
    "solver_status": np.dtype(np.int8),
    "fallback": np.dtype(np.bool_),
    "camera_yaw_rad": np.dtype(np.float64),
}
_NAMES = tuple(TRACE_COLUMNS)
#: Columns a trace may have after the others (module doc), name -> dtype, in file order.
OPTIONAL_TRACE_COLUMNS: dict[str, np.dtype[Any]] = {
    "faults": np.dtype(np.int16),
    "handover_interrupted": np.dtype(np.bool_),
}
#: The optional column of a mission with handover (``[handover] mode = "a3"``).
INTERRUPTED_COLUMN = "handover_interrupted"
_ALL_COLUMNS = {**TRACE_COLUMNS, **OPTIONAL_TRACE_COLUMNS}


class SolverStatus(IntEnum):
    """What the planner delivered at a step (``solver_status`` column)."""

    OK = 0
    FALLBACK_SHIFTED = 1
    FALLBACK_BRAKE = 2
    NOT_REPLANNED = 3


class ProcessingMode(IntEnum):
    """Where SLAM ran at a step (``mode`` column)."""

    EDGE = 0
    LOCAL = 1


#: How a mission ends: "unreachable" only on a verdict of the planner's belief (no path to the
#: destination); "stalled" when the planner made no progress although its field reaches it,
#: "collision" (inside a building) and "left_area" (outside the map) are planner defects that
#: campaigns count.
EndReason = Literal["arrived", "time_limit", "unreachable", "stalled", "collision", "left_area"]
END_REASONS: tuple[str, ...] = ("arrived", "time_limit", "unreachable", "stalled", "collision", "left_area")


@dataclass(frozen=True, eq=False)
class Trace:
    """Frozen column arrays of one mission, all of equal length (``len(trace)`` rows)."""

    columns: Mapping[str, NDArray[Any]]

    def __post_init__(self) -> None:
        missing = [n for n in _NAMES if n not in self.columns]
        extra = [n for n in self.columns if n not in _ALL_COLUMNS]
        if missing or extra:
            raise InputError(f"trace columns do not match: missing {missing}, unknown {extra}")
        lengths = {len(a) for a in self.columns.values()}
        if len(lengths) > 1:
            raise InputError(f"trace columns have different lengths {sorted(lengths)}")
        for n in self.names:
            a = self.columns[n]
            if a.dtype != _ALL_COLUMNS[n] or a.ndim != 1:
                raise InputError(f"trace column {n} must be 1-D {_ALL_COLUMNS[n]}, got {a.ndim}-D {a.dtype}")
            a.setflags(write=False)

    @property
    def names(self) -> tuple[str, ...]:
        """The trace's columns in file order: :data:`TRACE_COLUMNS`, then the optional ones it has."""
        return _NAMES + tuple(n for n in OPTIONAL_TRACE_COLUMNS if n in self.columns)

    def __len__(self) -> int:
        return len(self.columns["t_s"])

    def __getitem__(self, name: str) -> NDArray[Any]:
        return self.columns[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self.names)

    def with_column(self, name: str, values: NDArray[Any]) -> Trace:
        """This trace with optional column ``name`` (:data:`OPTIONAL_TRACE_COLUMNS`) set."""
        if name not in OPTIONAL_TRACE_COLUMNS:
            raise InputError(
                f"{name!r} is not an optional trace column ({', '.join(OPTIONAL_TRACE_COLUMNS)})"
            )
        return Trace({**self.columns, name: np.asarray(values)})

    @property
    def positions_m(self) -> NDArray[np.float64]:
        """(n, 3) positions."""
        return np.stack([self.columns["x_m"], self.columns["y_m"], self.columns["z_m"]], axis=1)

    @property
    def velocities_mps(self) -> NDArray[np.float64]:
        """(n, 3) velocities."""
        return np.stack([self.columns["vx_mps"], self.columns["vy_mps"], self.columns["vz_mps"]], axis=1)

    def equals(self, other: Trace) -> bool:
        """Same columns, column-wise exactly equal (NaN equals NaN)."""
        return (
            len(self) == len(other)
            and self.names == other.names
            and all(
                np.array_equal(self[n], other[n], equal_nan=self[n].dtype.kind == "f") for n in self.names
            )
        )


class TraceRecorder:
    """Collects one row per step; :meth:`freeze` turns the rows into a :class:`Trace`.

    Appends are a tuple build and a list append (no per-column array growth); every column is
    a required keyword, so a simulator cannot silently forget one.
    """

    def __init__(self) -> None:
        self._rows: list[tuple[Any, ...]] = []

    def __len__(self) -> int:
        return len(self._rows)

    def append(
        self,
        *,
        t_s: float,
        x_m: float,
        y_m: float,
        z_m: float,
        vx_mps: float,
        vy_mps: float,
        vz_mps: float,
        serving_bs: int,
        true_state: int,
        predicted_state: int,
        uplink_bps: float,
        downlink_bps: float,
        downlink_sinr_db: float,
        mode: int,
        update_rate_hz: float,
        speed_limit_mps: float,
        coverage: float,
        solver_status: int,
        fallback: bool,
        camera_yaw_rad: float,
    ) -> None:
        """Record the state of one step (order of arguments = :data:`TRACE_COLUMNS`)."""
        self._rows.append(
            (
                t_s,
                x_m,
                y_m,
                z_m,
                vx_mps,
                vy_mps,
                vz_mps,
                serving_bs,
                true_state,
                predicted_state,
                uplink_bps,
                downlink_bps,
                downlink_sinr_db,
                mode,
                update_rate_hz,
                speed_limit_mps,
                coverage,
                solver_status,
                fallback,
                camera_yaw_rad,
            )
        )

    def freeze(self) -> Trace:
        """The recorded rows as typed numpy columns (the recorder can keep appending)."""
        if not self._rows:
            return Trace({n: np.empty(0, dtype=d) for n, d in TRACE_COLUMNS.items()})
        cols = list(zip(*self._rows, strict=True))
        out: dict[str, NDArray[Any]] = {}
        for (name, dtype), values in zip(TRACE_COLUMNS.items(), cols, strict=True):
            arr = np.asarray(values)
            if dtype.kind in "iub" and arr.dtype.kind == "f":
                raise InputError(f"trace column {name} needs integer values, got floats")
            out[name] = arr.astype(dtype)
        return Trace(out)


def parquet_available() -> bool:
    """True when ``pyarrow`` can be imported (Parquet traces possible)."""
    try:
        import pyarrow
        import pyarrow.parquet  # noqa: F401
    except ImportError:
        return False
    return True


#: A trace file format: the file's suffix without the dot.
TraceFormat = Literal["csv", "parquet"]
TRACE_FORMATS: tuple[TraceFormat, ...] = ("csv", "parquet")


def check_trace_format(fmt: str) -> TraceFormat:
    """``fmt`` as a :data:`TraceFormat`, checked before any work so that a missing ``pyarrow``
    fails at once with one line (:class:`InputError`) instead of after the missions."""
    if fmt == "csv":
        return "csv"
    if fmt == "parquet":
        if not parquet_available():
            raise InputError(
                "Parquet traces need pyarrow: pip install 'ecaaf[parquet]' (or use --format csv)"
            )
        return "parquet"
    raise InputError(f"unknown trace format {fmt!r}; choose one of {', '.join(TRACE_FORMATS)}")


def _format(name: str, v: Any) -> str:
    if _ALL_COLUMNS[name].kind == "f":
        return repr(float(v))  # shortest repr that round-trips exactly
    return str(int(v))


def trace_to_csv_bytes(trace: Trace) -> bytes:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    names = trace.names
    w.writerow(names)
    cols = [trace[n] for n in names]
    for i in range(len(trace)):
        w.writerow([_format(n, c[i]) for n, c in zip(names, cols, strict=True)])
    return buf.getvalue().encode("utf-8")


def write_trace(trace: Trace, path: str | Path, fmt: Literal["auto", "csv", "parquet"] = "auto") -> Path:
    """Write atomically; ``auto`` follows the suffix (``.parquet`` or ``.csv``). Returns the path."""
    path = Path(path)
    kind = fmt if fmt != "auto" else ("parquet" if path.suffix == ".parquet" else "csv")
    if kind == "csv":
        atomic_write_bytes(path, trace_to_csv_bytes(trace))
        return path
    if not parquet_available():
        raise InputError(f"cannot write {path}: Parquet needs pyarrow (pip install 'ecaaf[parquet]')")
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.table({n: trace[n] for n in trace.names})
    sink = io.BytesIO()
    pq.write_table(table, sink)
    atomic_write_bytes(path, sink.getvalue())
    return path


def read_trace(path: str | Path) -> Trace:
    """Read a trace written by :func:`write_trace` (CSV or Parquet, by suffix)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"trace file not found: {path}")
    if path.suffix == ".parquet":
        if not parquet_available():
            raise InputError(f"cannot read {path}: Parquet needs pyarrow")
        import pyarrow.parquet as pq

        table = pq.read_table(path)
        return Trace(
            {
                n: np.asarray(table.column(n).to_numpy(), dtype=d)
                for n, d in _ALL_COLUMNS.items()
                if n in TRACE_COLUMNS or n in table.column_names
            }
        )
    with path.open(newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    header = tuple(rows[0]) if rows else ()
    optional = header[len(_NAMES) :]
    if header[: len(_NAMES)] != _NAMES or optional != tuple(
        n for n in OPTIONAL_TRACE_COLUMNS if n in optional
    ):
        raise InputError(f"{path}: not an ecaaf trace (header does not match the trace columns)")
    body = rows[1:]
    cols: dict[str, NDArray[Any]] = {}
    for j, name in enumerate(header):
        dtype = _ALL_COLUMNS[name]
        try:
            vals = [r[j] for r in body]
            if dtype.kind == "f":
                cols[name] = np.array([float(v) for v in vals], dtype=dtype)
            else:
                cols[name] = np.array([int(v) for v in vals], dtype=np.int64).astype(dtype)
        except (ValueError, IndexError):
            raise InputError(f"{path}: malformed value in column {name}") from None
    return Trace(cols)


@dataclass(frozen=True)
class SolverStats:
    """Planner statistics of one mission."""

    solve_times_s: tuple[float, ...] = ()
    iterations: tuple[int, ...] = ()
    fallback_shifted_count: int = 0
    fallback_brake_count: int = 0
    field_times_s: tuple[float, ...] = ()  # time-to-go field wall time per replanning step
    prepare_field_s: float = 0.0  # the pre-flight field solve (OnlinePlanner.prepare)

    @property
    def fallback_count(self) -> int:
        return self.fallback_shifted_count + self.fallback_brake_count


@dataclass(frozen=True, eq=False)
class MissionResult:
    """Everything one strategy's mission produced."""

    strategy: str
    trace: Trace
    end_reason: EndReason
    reason_text: str = ""
    solver: SolverStats = field(default_factory=SolverStats)
    #: The planner's state at its last replanning step, for a mission that did not arrive
    #: (None when it arrived or never replanned).
    planner_state: PlannerState | None = None
    #: The faults that took effect (:mod:`ecaaf.sim.faults`); None when no fault was enabled.
    faults: FaultLog | None = None

    def __post_init__(self) -> None:
        if self.end_reason not in END_REASONS:
            raise InputError(f"end_reason must be one of {', '.join(END_REASONS)}, got {self.end_reason!r}")

    @property
    def arrived(self) -> bool:
        return self.end_reason == "arrived"
