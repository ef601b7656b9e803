"""``ecaaf campaign``: bad input is one line and exit 2; a run prints Table 1."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import ecaaf.experiments.campaign as campaign_mod
from ecaaf.cli import main


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    rc = main(argv)
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def test_impossible_endpoints_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = tmp_path / "s.toml"
    cfg.write_text("[campaign]\ndistance_min_m = 900.0\ndistance_max_m = 1000.0\n")
    out = tmp_path / "c"
    rc, _, err = _run(
        ["campaign", "--tests", "1", "--config", str(cfg), "--out", str(out), "--no-progress"], capsys
    )
    assert rc == 2 and err.startswith("error: ") and err.count("\n") == 1
    assert not (out / "tests").exists() or not any((out / "tests").iterdir())


@pytest.mark.parametrize("argv", [["--tests", "0"], ["--workers", "0"], ["--tests", "two"]])
def test_bad_numbers(argv: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc, _, err = _run(["campaign", *argv, "--out", str(tmp_path / "c")], capsys)
    assert rc == 2 and err.startswith("error: ") and err.count("\n") == 1


def test_out_is_a_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "f"
    f.write_text("keep")
    rc, _, err = _run(["campaign", "--out", str(f)], capsys)
    assert rc == 2 and "is a file" in err and f.read_text() == "keep"


def test_run_then_unreachable_dask(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(campaign_mod, "DEFAULT_RUNNER", "straight_runner:run_straight_test")
    out = tmp_path / "c"
    rc, text, _ = _run(
        [
            "campaign",
            "--tests",
            "2",
            "--seed",
            "5",
            "--workers",
            "1",
            "--out",
            str(out),
            "--no-progress",
            "--bootstrap",
            "200",
        ],
        capsys,
    )
    assert rc == 0 and "Table 1 over 2 tests" in text and "(971)" in text
    summary = json.loads((out / "summary.json").read_text())
    assert summary["seed"] == 5 and summary["table1_bootstrap"]["resamples"] == 200
    before = {p.name: p.read_bytes() for p in (out / "tests").iterdir()}
    rc, _, err = _run(
        [
            "campaign",
            "--tests",
            "3",
            "--seed",
            "5",
            "--out",
            str(out),
            "--dask",
            "tcp://127.0.0.1:9",
            "--dask-timeout-s",
            "1",
            "--no-progress",
        ],
        capsys,
    )
    assert rc == 2 and "cannot reach the Dask scheduler" in err and err.count("\n") == 1
    assert {p.name: p.read_bytes() for p in (out / "tests").iterdir()} == before
    rc, _, err = _run(
        ["campaign", "--tests", "2", "--seed", "6", "--workers", "1", "--out", str(out), "--no-progress"],
        capsys,
    )
    assert rc == 2 and "different configuration" in err


def test_config_without_valid_endpoints(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(campaign_mod, "DEFAULT_RUNNER", "straight_runner:run_straight_test")
    cfg = tmp_path / "far.toml"
    cfg.write_text("[campaign]\ndistance_min_m = 600.0\ndistance_max_m = 700.0\n")
    rc, _, err = _run(
        ["campaign", "--config", str(cfg), "--out", str(tmp_path / "c"), "--no-progress"], capsys
    )
    assert rc == 2 and err.count("\n") == 1 and "exceeds the largest free-space span" in err
    assert not (tmp_path / "c").exists()
