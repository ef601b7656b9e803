"""Trace recorder: typed columns, CSV (and Parquet) round trip, atomic writing, MissionResult."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from ecaaf.errors import InputError
from ecaaf.sim.trace import (
    TRACE_COLUMNS,
    MissionResult,
    SolverStatus,
    Trace,
    TraceRecorder,
    check_trace_format,
    parquet_available,
    read_trace,
    write_trace,
)


def _trace(n: int = 5) -> Trace:
    rec = TraceRecorder()
    for k in range(n):
        rec.append(
            t_s=0.1 * k,
            x_m=1.0 / 3 + k,
            y_m=2.0,
            z_m=30.0,
            vx_mps=10.0,
            vy_mps=-0.0,
            vz_mps=1e-17,
            serving_bs=2,
            true_state=2 if k % 2 else 0,
            predicted_state=k % 3,
            uplink_bps=1.5e7,
            downlink_bps=np.float64(2e7),
            downlink_sinr_db=float("nan") if k == 3 else -3.25,
            mode=k % 2,
            update_rate_hz=7.5,
            speed_limit_mps=3.75,
            coverage=0.125 * k,
            solver_status=int(SolverStatus.NOT_REPLANNED),
            fallback=k == 4,
        )
    return rec.freeze()


def test_columns_and_dtypes() -> None:
    tr = _trace()
    assert len(tr) == 5 and list(tr) == list(TRACE_COLUMNS)
    for name, dtype in TRACE_COLUMNS.items():
        assert tr[name].dtype == dtype
    assert tr["true_state"].tolist() == [0, 2, 0, 2, 0]
    assert tr["fallback"].tolist() == [False] * 4 + [True]
    assert tr.positions_m.shape == (5, 3)
    with pytest.raises(ValueError):
        tr["x_m"][0] = 1.0  # frozen


def test_empty_trace() -> None:
    tr = TraceRecorder().freeze()
    assert len(tr) == 0 and tr["mode"].dtype == np.int8


def test_integer_column_rejects_floats() -> None:
    rec = TraceRecorder()
    row = dict(
        t_s=0.0,
        x_m=0.0,
        y_m=0.0,
        z_m=0.0,
        vx_mps=0.0,
        vy_mps=0.0,
        vz_mps=0.0,
        serving_bs=0,
        true_state=0.5,
        predicted_state=0,
        uplink_bps=0.0,
        downlink_bps=0.0,
        downlink_sinr_db=0.0,
        mode=0,
        update_rate_hz=0.0,
        speed_limit_mps=0.0,
        coverage=0.0,
        solver_status=0,
        fallback=False,
    )
    rec.append(**row)  # type: ignore[arg-type]
    with pytest.raises(InputError, match="true_state"):
        rec.freeze()


def test_csv_round_trip_is_exact(tmp_path: Path) -> None:
    tr = _trace()
    path = write_trace(tr, tmp_path / "t.csv")
    back = read_trace(path)
    assert back.equals(tr)
    assert path.read_text().splitlines()[0] == ",".join(TRACE_COLUMNS)


def test_empty_csv_round_trip(tmp_path: Path) -> None:
    tr = TraceRecorder().freeze()
    assert read_trace(write_trace(tr, tmp_path / "e.csv")).equals(tr)


def test_read_rejects_foreign_csv(tmp_path: Path) -> None:
    p = tmp_path / "x.csv"
    p.write_text("a,b\n1,2\n")
    with pytest.raises(InputError, match="not an ecaaf trace"):
        read_trace(p)


def test_parquet_round_trip_or_clear_error(tmp_path: Path) -> None:
    tr = _trace()
    if parquet_available():
        assert read_trace(write_trace(tr, tmp_path / "t.parquet")).equals(tr)
    else:
        with pytest.raises(InputError, match="pyarrow"):
            write_trace(tr, tmp_path / "t.parquet")
        assert not list(tmp_path.iterdir())


def test_trace_format_is_explicit(monkeypatch: pytest.MonkeyPatch) -> None:
    """CSV is always there; Parquet only when asked for, and without pyarrow it fails at once
    with one line instead of switching formats silently."""
    assert check_trace_format("csv") == "csv"
    with pytest.raises(InputError, match="unknown trace format 'xlsx'; choose one of csv, parquet"):
        check_trace_format("xlsx")
    monkeypatch.setitem(sys.modules, "pyarrow", None)  # as on a machine without pyarrow
    monkeypatch.setitem(sys.modules, "pyarrow.parquet", None)
    assert not parquet_available()
    with pytest.raises(InputError, match=r"Parquet traces need pyarrow: pip install 'ecaaf\[parquet\]'"):
        check_trace_format("parquet")


def test_write_is_atomic(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import ecaaf.sim.trace as trace_mod

    path = write_trace(_trace(2), tmp_path / "t.csv")
    before = path.read_bytes()

    def broken(trace: Trace) -> bytes:
        raise OSError("disk full")

    monkeypatch.setattr(trace_mod, "trace_to_csv_bytes", broken)
    with pytest.raises(OSError):
        write_trace(_trace(5), path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["t.csv"]


def test_mission_result_validates_reason() -> None:
    res = MissionResult("ecaaf", _trace(), "arrived", "within 3 m of the destination")
    assert res.arrived and res.solver.fallback_count == 0
    with pytest.raises(InputError, match="end_reason"):
        MissionResult("ecaaf", _trace(), "crashed")  # type: ignore[arg-type]


def test_optional_faults_column_round_trips_and_is_checked(tmp_path: Path) -> None:
    tr = _trace()
    flagged = tr.with_column("faults", np.array([0, 1, 5, 32, 0], dtype=np.int16))
    assert flagged.names == (*TRACE_COLUMNS, "faults") and list(tr) == list(TRACE_COLUMNS)
    assert not flagged.equals(tr) and not tr.equals(flagged)
    path = write_trace(flagged, tmp_path / "f.csv")
    assert path.read_text().splitlines()[0] == ",".join([*TRACE_COLUMNS, "faults"])
    assert read_trace(path).equals(flagged)
    if parquet_available():
        assert read_trace(write_trace(flagged, tmp_path / "f.parquet")).equals(flagged)
    with pytest.raises(InputError, match="faults must be 1-D int16"):
        tr.with_column("faults", np.zeros(5))
    with pytest.raises(InputError, match="different lengths"):
        tr.with_column("faults", np.zeros(4, dtype=np.int16))
    with pytest.raises(InputError, match="not an optional trace column"):
        tr.with_column("x_m", np.zeros(5))
    text = path.read_text().splitlines()
    for header in (text[0] + ",faults", text[0].replace(",faults", ",meteor")):
        bad = tmp_path / "bad.csv"
        bad.write_text("\n".join([header, *text[1:]]) + "\n")
        with pytest.raises(InputError, match="not an ecaaf trace"):
            read_trace(bad)
