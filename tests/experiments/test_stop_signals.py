"""Stop signals on real processes: Ctrl-C (SIGINT) and SIGTERM end every command and executor in
one line with exit code 130 / 143, leave no worker or resource-tracker process behind, save no
record of an interrupted test (even when the solver swallowed the interrupt), and a rerun
resumes to exactly the records of an uninterrupted campaign."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ecaaf.experiments.campaign import run_campaign

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")

HERE = Path(__file__).resolve().parent
SRC = HERE.parents[1] / "src"
RUNNER = "slow_runner:run_slow_test"


def _env(markers: Path, **extra: str) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(HERE), str(SRC), *filter(None, [env.get("PYTHONPATH")])])
    env["ECAAF_TEST_MARKERS"] = str(markers)
    env.update(extra)
    return env


def _children(pid: int) -> set[int]:
    """Every live process whose parent is ``pid`` (workers, the resource tracker)."""
    out = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.add(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _start(argv: list[str], markers: Path, **env: str) -> subprocess.Popen[str]:
    """The ecaaf command with the slow runner, in a process group of its own (as a terminal's job)."""
    markers.mkdir(exist_ok=True)
    return subprocess.Popen(
        [sys.executable, str(HERE / "cli_driver.py"), RUNNER, *argv],
        env=_env(markers, **env),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def _wait_for(cond: object, timeout_s: float, proc: subprocess.Popen[str]) -> None:
    end = time.monotonic() + timeout_s
    while not cond():  # type: ignore[operator]
        if proc.poll() is not None:
            raise AssertionError(f"exited early ({proc.returncode}): {proc.communicate()[1]}")
        if time.monotonic() > end:
            proc.kill()
            raise AssertionError(f"timed out waiting: {proc.communicate()[1]}")
        time.sleep(0.05)


def _stop(
    proc: subprocess.Popen[str], signum: int, timeout_s: float, group: bool = False
) -> tuple[int, str, float]:
    """Send ``signum`` to the process (or its whole group); its exit code, stderr and the seconds it took."""
    t0 = time.monotonic()
    if group:
        os.killpg(proc.pid, signum)
    else:
        proc.send_signal(signum)
    try:
        _, err = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise AssertionError(f"still running {timeout_s} s after {signal.Signals(signum).name}") from None
    return proc.returncode, err, time.monotonic() - t0


def _one_error_line(err: str, signum: int) -> None:
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("CasADi - ")]
    assert "Traceback" not in err, err
    assert [ln for ln in lines if ln.startswith("error: ")] == [
        f"error: interrupted by {signal.Signals(signum).name}"
    ]
    assert lines[-1].startswith("error: "), err


def _records(out: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted((out / "tests").glob("*.json"))}


def _started(markers: Path) -> set[int]:
    return {int(p.name.split("_")[1]) for p in markers.glob("started_*")}


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> dict[str, bytes]:
    """The records of the uninterrupted 4-test campaign (seed 11) with the same runner."""
    out = tmp_path_factory.mktemp("ref") / "c"
    from ecaaf.config import Scenario

    run_campaign(Scenario(seed=11), out, tests=4, runner=RUNNER, workers=1, progress=False)
    return _records(out)


ARGV = ["campaign", "--tests", "4", "--seed", "11", "--no-progress"]


def _resume(out: Path) -> None:
    """Rerun the campaign in ``out`` to its end (in this process: the same code as the command)."""
    from ecaaf.config import Scenario

    run_campaign(Scenario(seed=11), out, tests=4, runner=RUNNER, workers=1, progress=False)


@pytest.mark.parametrize(
    ("signum", "code", "group"),
    [(signal.SIGINT, 130, True), (signal.SIGTERM, 143, False)],
    ids=["ctrl-c-to-the-terminal-group", "sigterm-to-the-parent"],
)
def test_pool_campaign_stops_its_workers_and_resumes_exactly(
    signum: int, code: int, group: bool, tmp_path: Path, reference: dict[str, bytes]
) -> None:
    """SIGTERM to the campaign's parent left the workers and the resource tracker alive for good.
    Ctrl-C in a terminal signals the whole process group: the workers ignore it, the parent
    stops them."""
    out, markers = tmp_path / "c", tmp_path / "m"
    proc = _start([*ARGV, "--workers", "2", "--out", str(out)], markers, ECAAF_TEST_SLEEP_S="30")
    _wait_for(lambda: len(_started(markers)) == 2, 60, proc)
    kids = _children(proc.pid)
    assert len(kids) >= 3  # two workers and the resource tracker
    rc, err, took = _stop(proc, signum, 30, group=group)
    assert rc == code and took < 15
    _one_error_line(err, signum)
    deadline = time.monotonic() + 10
    while any(_alive(k) for k in kids) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not [k for k in kids if _alive(k)]  # no orphan: workers, resource tracker
    assert _records(out) == {}  # both running tests were interrupted: no record of either
    _resume(out)
    assert _records(out) == reference


def test_a_swallowed_interrupt_saves_no_record_and_stops_promptly(
    tmp_path: Path, reference: dict[str, bytes]
) -> None:
    """In-process (--workers 1) the solver (CasADi/IPOPT) caught the interrupt and the test ran on
    and was saved with a changed result; now the stop is raised again and nothing is saved."""
    from ecaaf.config import Scenario

    out, markers = tmp_path / "c", tmp_path / "m"
    run_campaign(Scenario(seed=11), out, tests=1, runner=RUNNER, workers=1, progress=False)
    # test 1 spends 60 s in IPOPT solves
    proc = _start(
        [*ARGV, "--workers", "1", "--out", str(out)], markers, ECAAF_TEST_SLEEP_S="60", ECAAF_TEST_SOLVE="1"
    )
    _wait_for(lambda: 1 in _started(markers), 60, proc)
    time.sleep(1.0)  # inside the solves
    rc, err, took = _stop(proc, signal.SIGINT, 30)
    assert rc == 130 and took < 10, (rc, took, err)
    _one_error_line(err, signal.SIGINT)
    assert set(_records(out)) == {"test_00000.json"}
    _resume(out)
    assert _records(out) == reference


def test_case_study_ctrl_c_is_one_line_and_130(tmp_path: Path) -> None:
    """Ctrl-C during `ecaaf case-study` exited 0 with no output; it now stops the mission."""
    cfg = tmp_path / "small.toml"
    cfg.write_text(
        "seed = 3\n[area]\nsize_x_m = 200.0\nsize_y_m = 200.0\n[mission]\nstart_dest_distance_m = 110.0\n"
    )
    out = tmp_path / "cs"
    proc = subprocess.Popen(
        [sys.executable, "-m", "ecaaf", "case-study", "--config", str(cfg), "--out", str(out)],
        env={**_env(tmp_path), "ECAAF_MPC_COMPILE": "0"},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stderr is not None
    seen = []
    for line in proc.stderr:  # the log says when the first mission flies
        seen.append(line)
        if "flying" in line:
            break
    time.sleep(0.5)
    rc, err, took = _stop(proc, signal.SIGINT, 60)
    assert rc == 130 and took < 20, "".join(seen) + err
    _one_error_line(err, signal.SIGINT)
    assert not out.exists() or not (out / "metrics.json").exists()


def test_a_lost_dask_scheduler_keeps_finished_records_and_resumes(
    tmp_path: Path, reference: dict[str, bytes]
) -> None:
    """The scheduler dies mid-campaign: one line, exit 2, the finished records kept; a rerun completes."""
    pytest.importorskip("distributed")
    markers = tmp_path / "m"
    markers.mkdir()
    env = _env(markers, ECAAF_TEST_SLEEP_S="1")
    sched_file = tmp_path / "scheduler.json"
    dask_cli = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    scheduler = subprocess.Popen(
        [
            *dask_cli,
            "--scheduler-file",
            str(sched_file),
            "--port",
            "0",
            "--no-dashboard",
            "--host",
            "127.0.0.1",
        ],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    worker = None
    try:
        end = time.monotonic() + 60
        while not (sched_file.exists() and sched_file.stat().st_size) and time.monotonic() < end:
            time.sleep(0.1)
        address = json.loads(sched_file.read_text())["address"]
        worker = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "distributed.cli.dask_worker",
                address,
                "--nthreads",
                "1",
                "--no-dashboard",
            ],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        out = tmp_path / "c"
        proc = _start(
            [*ARGV, "--dask", address, "--dask-timeout-s", "3", "--out", str(out)],
            markers,
            ECAAF_TEST_SLEEP_S="1.5",
        )
        _wait_for(lambda: len(_records(out)) >= 1, 90, proc)
        scheduler.kill()
        _, err = proc.communicate(timeout=60)
        lines = [ln for ln in err.splitlines() if ln.strip()]
        assert proc.returncode == 2 and "Traceback" not in err, err
        assert [ln for ln in lines if ln.startswith("error: ")] == [lines[-1]]
        assert "scheduler-connection-lost" in lines[-1] and "rerun to resume" in lines[-1]
        kept = _records(out)
        assert kept and all(reference[name] == raw for name, raw in kept.items())
    finally:
        for p in (worker, scheduler):
            if p is not None:
                p.kill()
                p.wait(30)
    _resume(out)
    assert _records(out) == reference
