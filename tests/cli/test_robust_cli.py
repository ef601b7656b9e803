"""The ecaaf command under bad input and stop signals: each example of the robustness report
ends in one line on stderr and the right exit code, before any work where it can be known."""

from __future__ import annotations

import errno
import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from ecaaf.cli import main


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    rc = main(argv)
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def _one_error_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert "Traceback" not in err, err
    errors = [ln for ln in lines if ln.startswith("error: ")]
    assert len(errors) == 1 and lines[-1] == errors[0], err
    return errors[0]


def _refuse_work(monkeypatch: pytest.MonkeyPatch) -> None:
    """Any simulation or city build fails the test: the checks must come before any work."""

    def no_work(*args: object, **kwargs: object) -> None:
        raise AssertionError("work started before the input was checked")

    import ecaaf.experiments.campaign as campaign
    import ecaaf.experiments.case_study as case_study
    import ecaaf.world as world

    monkeypatch.setattr(case_study, "run_case_study", no_work)
    monkeypatch.setattr(world, "build_city", no_work)
    monkeypatch.setattr(campaign, "derive_test_scenario", no_work)


@pytest.mark.parametrize(
    "argv",
    [
        ["case-study", "--out", "{f}/out"],
        ["city", "--out", "{f}/c.geojson"],
        ["city", "--out", "c.geojson", "--png", "{f}/sub/c.png"],
        ["radiomap", "--seed", "1", "--out", "{f}/r.npz"],
        ["campaign", "--tests", "1", "--out", "{f}/c", "--no-progress"],
        ["sweep", "{sweep}", "--out", "{f}/s", "--no-progress"],
    ],
)
def test_out_below_a_regular_file_is_one_line_before_any_work(
    argv: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    f = tmp_path / "f"
    f.write_text("keep")
    sweep = tmp_path / "s.toml"
    sweep.write_text('tests = 1\n[grid]\n"uav.max_speed_mps" = [10.0, 12.0]\n')
    monkeypatch.chdir(tmp_path)
    _refuse_work(monkeypatch)
    t0 = time.perf_counter()
    rc, _, err = _run([a.format(f=f, sweep=sweep) for a in argv], capsys)
    assert rc == 2 and f"{f} is a file" in _one_error_line(err)
    assert time.perf_counter() - t0 < 10 and f.read_text() == "keep"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f", "s.toml"]


def test_an_os_error_while_writing_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import ecaaf.world.geojson as geojson

    def full(city: object, path: object) -> None:
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(geojson, "write_city_geojson", full)
    out = tmp_path / "c.geojson"
    rc, _, err = _run(["city", "--seed", "1", "--out", str(out)], capsys)
    assert rc == 2 and _one_error_line(err) == f"error: {out}: No space left on device"


@pytest.mark.parametrize("exc", [MemoryError, RecursionError])
def test_memory_and_recursion_errors_are_one_line(
    exc: type[BaseException],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import ecaaf.world as world

    def fail(*args: object) -> None:
        raise exc()

    monkeypatch.setattr(world, "build_city", fail)
    rc, _, err = _run(["city", "--seed", "1", "--out", str(tmp_path / "c.geojson")], capsys)
    line = _one_error_line(err)
    assert rc == 2 and ("out of memory" in line if exc is MemoryError else "nested too deeply" in line)


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        (
            '[mission]\nstrategies = ["nope"]\n',
            "mission.strategies: unknown strategy 'nope'; known: baseline",
        ),
        ("[uav]\nmax_speed_mps = true\n", "uav.max_speed_mps: Input should be a valid number, not a boolean"),
        ("[mission]\ntime_limit_s = " + "[" * 50_000 + "]" * 50_000 + "\n", "nested too deeply"),
    ],
)
def test_config_validate_wrong_verdicts(
    text: str, fragment: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = tmp_path / "s.toml"
    cfg.write_text(text)
    rc, out, err = _run(["config", "validate", str(cfg)], capsys)
    assert rc == 2 and out == "" and fragment in _one_error_line(err)


@pytest.mark.parametrize(
    ("properties", "fragment"),
    [
        ('["height", 20]', "'properties' must be an object, got list"),
        ('"tall"', "'properties' must be an object, got str"),
        ('{"height": 999}', "exceeds city.height_max_m (150.0 m)"),
    ],
)
def test_geojson_properties_and_heights_are_checked(
    properties: str, fragment: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    gj = tmp_path / "in.geojson"
    gj.write_text(
        '{"type": "FeatureCollection", "features": [{"type": "Feature", "geometry": '
        '{"type": "Polygon", "coordinates": [[[10,10],[50,10],[50,50],[10,50],[10,10]]]}, '
        f'"properties": {properties}}}]}}'
    )
    cfg = tmp_path / "s.toml"
    cfg.write_text(f'[city]\nsource = "geojson"\ngeojson_path = "{gj}"\n')
    rc, _, err = _run(["city", "--config", str(cfg), "--out", str(tmp_path / "c.geojson")], capsys)
    line = _one_error_line(err)
    assert rc == 2 and fragment in line and "feature 0" in line and str(gj) in line


def test_a_run_above_the_memory_cap_is_refused_saying_how_much(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    _refuse_work(monkeypatch)
    cfg = tmp_path / "fine.toml"
    cfg.write_text("[radiomap]\nxy_step_m = 0.05\n")  # 8000^2 x 9 points x 3 BSs
    argv = ["--max-memory-gib", "64", "case-study", "--config", str(cfg), "--out", str(tmp_path / "o")]
    rc, _, err = _run(argv, capsys)
    line = _one_error_line(err)
    assert rc == 2 and "the case study would need about" in line and "above the cap of 64.0 GiB" in line
    rc, _, err = _run(["--max-memory-gib", "0.01", "case-study", "--out", str(tmp_path / "o")], capsys)
    line = _one_error_line(err)
    assert rc == 2 and "above the cap of 10.2 MiB" in line
    monkeypatch.setenv("ECAAF_MAX_MEMORY_GIB", "0.01")
    rc, _, err = _run(["radiomap", "--seed", "1", "--out", str(tmp_path / "r.npz")], capsys)
    assert rc == 2 and "the radio map would need about" in _one_error_line(err)
    assert not (tmp_path / "o").exists() and not (tmp_path / "r.npz").exists()


def test_radiomap_refuses_an_archive_declaring_more_than_the_grid(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import zipfile

    bad = tmp_path / "explored.npz"
    with zipfile.ZipFile(bad, "w") as zf:  # 1 KB declaring 60 GiB arrays, no data
        for name, shape in (
            ("lower_m", (90_000, 90_000)),
            ("upper_m", (90_000, 90_000)),
            ("quality", (90_000, 90_000)),
        ):
            with zf.open(f"{name}.npy", "w") as fh:
                descr = "|i1" if name == "quality" else "<f8"
                np.lib.format.write_array_header_1_0(
                    fh, {"descr": descr, "fortran_order": False, "shape": shape}
                )
        for name in ("cell_m", "prior_max_m"):
            with zf.open(f"{name}.npy", "w") as fh:
                np.lib.format.write_array(fh, np.float64(1.0))
    out = tmp_path / "r.npz"
    rc, _, err = _run(["radiomap", "--seed", "1", "--explored", str(bad), "--out", str(out)], capsys)
    assert (
        rc == 2
        and "explored map has shape (90000, 90000), the city grid is (400, 400)" in _one_error_line(err)
    )
    assert not out.exists()


@pytest.mark.parametrize(("signum", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_stop_signal_is_one_line_and_128_plus_its_number(
    signum: int,
    code: int,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Ctrl-C during `ecaaf case-study` exited 0 with no output (typer returned 130, main dropped it)."""
    import ecaaf.experiments.case_study as case_study

    def flying(*args: object, **kwargs: object) -> None:
        os.kill(os.getpid(), signum)
        time.sleep(5)
        raise AssertionError("the signal did not stop the run")

    monkeypatch.setattr(case_study, "run_case_study", flying)
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    rc, out, err = _run(["case-study", "--out", str(tmp_path / "o")], capsys)
    assert rc == code and out == ""
    assert _one_error_line(err) == f"error: interrupted by {signal.Signals(signum).name}"
    assert {s: signal.getsignal(s) for s in before} == before  # the handlers are put back


def test_a_keyboard_interrupt_typer_caught_is_still_one_line_and_130(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import ecaaf.experiments.case_study as case_study

    def interrupted(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(case_study, "run_case_study", interrupted)
    rc, _, err = _run(["case-study", "--out", str(tmp_path / "o")], capsys)
    assert rc == 130 and _one_error_line(err) == "error: interrupted by SIGINT"
