"""Campaign records: a checksum of their content, checked with their structure on reuse; an
edited or malformed record is one line naming the file (or, with --rerun-invalid, a test run
again); an unknown strategy leaves no manifest; a Dask peer that never answers is bounded."""

from __future__ import annotations

import json
import shutil
import socket
import threading
import time
from pathlib import Path

import pytest

import ecaaf.experiments.campaign as campaign_mod
from ecaaf.cli import main
from ecaaf.config import Scenario
from ecaaf.experiments.campaign import record_path, run_campaign
from ecaaf.experiments.campaign_store import record_checksum

RUNNER = "straight_runner:run_straight_test"


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    rc = main(argv)
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def _error_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert "Traceback" not in err and lines and lines[-1].startswith("error: "), err
    assert sum(ln.startswith("error: ") for ln in lines) == 1
    return lines[-1]


@pytest.fixture(scope="module")
def template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished 3-test campaign (seed 5, the straight runner), as ``ecaaf campaign`` writes it."""
    out = tmp_path_factory.mktemp("template") / "c"
    run_campaign(Scenario(seed=5), out, tests=3, runner=RUNNER, workers=1, progress=False)
    return out


@pytest.fixture
def finished(
    template: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> tuple[Path, dict[str, bytes]]:
    """A copy of the template campaign and its record files; the command runs the straight runner."""
    monkeypatch.setattr(campaign_mod, "DEFAULT_RUNNER", RUNNER)
    out = tmp_path / "c"
    shutil.copytree(template, out)
    return out, {p.name: p.read_bytes() for p in sorted((out / "tests").iterdir())}


ARGV = ["campaign", "--tests", "3", "--seed", "5", "--workers", "1", "--no-progress"]


def test_each_record_carries_the_checksum_of_its_content(finished: tuple[Path, dict[str, bytes]]) -> None:
    _, records = finished
    for raw in records.values():
        rec = json.loads(raw)
        assert len(rec["checksum"]) == 64 and rec["checksum"] == record_checksum(rec)
        rec["metrics"]["ecaaf"]["distance_m"] += 1e-9
        assert record_checksum(rec) != rec["checksum"]


def _edit(path: Path, change: object) -> None:
    rec = json.loads(path.read_text())
    change(rec)  # type: ignore[operator]
    path.write_text(json.dumps(rec, indent=2))


@pytest.mark.parametrize(
    ("change", "problem"),
    [
        # the example: an edited but valid record was reused and changed Table 1
        (
            lambda r: r["metrics"]["ecaaf"].update(distance_m=r["metrics"]["ecaaf"]["distance_m"] * 0.5),
            "checksum mismatch",
        ),
        (lambda r: r["metrics"].pop("globemap"), "'metrics' has ['baseline', 'ecaaf']"),  # was a KeyError
        (lambda r: r.pop("seed"), "no 'seed'"),
        (
            lambda r: r["metrics"]["baseline"].update(duration_s="long"),
            "duration_s is 'long', not a finite number",
        ),
        (lambda r: r["metrics"]["baseline"].update(arrived=1), "do not read back"),
        (lambda r: r.update(start_m=[1.0]), "'start_m' is not an (x, y) pair"),
        (lambda r: r.update(test=True), "'test' is True"),
        # the safety figures are part of the record: edited, missing or malformed
        (lambda r: r["safety"]["ecaaf"].update(collisions=1), "checksum mismatch"),
        (lambda r: r.pop("safety"), "no 'safety'"),
        (lambda r: r["safety"].pop("ecaaf"), "'safety' has ['baseline', 'globemap']"),
        (
            lambda r: r["safety"]["baseline"].update(steps="many"),
            "safety figures of 'baseline': safety figure steps",
        ),
    ],
)
def test_a_tampered_or_malformed_record_is_one_line_naming_the_file(
    finished: tuple[Path, dict[str, bytes]], capsys: pytest.CaptureFixture[str], change: object, problem: str
) -> None:
    out, records = finished
    target = record_path(out, 1)
    _edit(target, change)
    summary = (out / "summary.json").read_bytes()
    rc, _, err = _run([*ARGV, "--out", str(out)], capsys)
    line = _error_line(err)
    assert rc == 2 and f"{target}: invalid test record: " in line and problem in line
    assert "--rerun-invalid" in line
    assert (out / "summary.json").read_bytes() == summary  # Table 1 untouched
    # --rerun-invalid runs that test again: the campaign is as if never edited
    rc, text, _ = _run([*ARGV, "--out", str(out), "--rerun-invalid"], capsys)
    assert rc == 0 and "1 tests run, 2 reused" in text
    assert {p.name: p.read_bytes() for p in sorted((out / "tests").iterdir())} == records
    assert (out / "summary.json").read_bytes() == summary


@pytest.mark.parametrize("body", ["", "{", "[1, 2]", "[" * 100_000 + "]" * 100_000, "\udcff"])
def test_an_unreadable_record_is_one_line_naming_the_file(
    finished: tuple[Path, dict[str, bytes]], capsys: pytest.CaptureFixture[str], body: str
) -> None:
    out, records = finished
    target = record_path(out, 2)
    target.write_bytes(body.encode("utf-8", "surrogateescape"))
    rc, _, err = _run([*ARGV, "--out", str(out)], capsys)
    assert rc == 2 and str(target) in _error_line(err)
    rc, _, _ = _run([*ARGV, "--out", str(out), "--rerun-invalid"], capsys)
    assert rc == 0 and target.read_bytes() == records[target.name]


@pytest.mark.parametrize("cmd", ["campaign", "sweep"])
def test_an_unknown_strategy_leaves_no_manifest(
    cmd: str, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """An unknown strategy wrote manifest.json before failing, and that blocked any rerun there."""
    monkeypatch.setattr(campaign_mod, "DEFAULT_RUNNER", RUNNER)
    cfg = tmp_path / "s.toml"
    cfg.write_text('[mission]\nstrategies = ["baseline", "nope"]\n')
    sweep = tmp_path / "sweep.toml"
    sweep.write_text('tests = 1\n[grid]\n"uav.max_speed_mps" = [10.0, 12.0]\n')
    out = tmp_path / "out"
    argv = [
        cmd,
        *([str(sweep)] if cmd == "sweep" else ["--tests", "1"]),
        "--config",
        str(cfg),
        "--out",
        str(out),
    ]
    rc, _, err = _run([*argv, "--no-progress"], capsys)
    assert rc == 2 and "unknown strategy 'nope'; known: baseline, ecaaf, globemap" in _error_line(err)
    assert not list(out.rglob("manifest.json")) and not list(out.rglob("*.json"))


def test_run_campaign_refuses_an_unknown_strategy_before_writing(tmp_path: Path) -> None:
    from ecaaf.errors import InputError

    s = Scenario.model_validate({"mission": {"strategies": ["ecaaf", "nope"]}, "campaign": {"tests": 1}})
    with pytest.raises(InputError, match="unknown strategy 'nope'"):
        run_campaign(s, tmp_path / "c", runner=RUNNER, progress=False)
    assert not (tmp_path / "c").exists()


def test_a_dask_peer_that_accepts_and_never_answers_is_bounded(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """--dask-timeout-s covered only the TCP connect: a silent peer hung the handshake for good."""
    pytest.importorskip("distributed")
    monkeypatch.setattr(campaign_mod, "DEFAULT_RUNNER", RUNNER)
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    held: list[socket.socket] = []

    def accept() -> None:
        while True:
            try:
                held.append(server.accept()[0])
            except OSError:
                return

    threading.Thread(target=accept, daemon=True).start()
    out = tmp_path / "c"
    address = f"tcp://127.0.0.1:{server.getsockname()[1]}"
    t0 = time.perf_counter()
    try:
        rc, _, err = _run(
            [
                "campaign",
                "--tests",
                "1",
                "--out",
                str(out),
                "--dask",
                address,
                "--dask-timeout-s",
                "1",
                "--no-progress",
            ],
            capsys,
        )
    finally:
        server.close()
        for c in held:
            c.close()
    assert rc == 2 and f"cannot reach the Dask scheduler at {address} within 1 s" in _error_line(err)
    assert held  # it did accept the connection
    assert time.perf_counter() - t0 < 15  # planning (one test's city) + 1 s, not minutes
    assert not out.exists()
