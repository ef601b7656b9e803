"""The Sec. V-B Monte Carlo campaign: resumable, parallel (processes or Dask), deterministic.

Test i gets its own scenario: the seed is drawn from ``scenario.rng("campaign", "test", i)`` (so
it depends only on the root seed and i), the city is built from that seed and the endpoints are
drawn in free street space with ``rng("campaign", "endpoints")`` of the test's scenario, at least
``planning.safety_margin_m`` from buildings, and written into ``mission.start_m/destination_m``.
The injected runner ``run_test(scenario, test_index) -> dict[str, MissionMetrics]`` flies every
configured strategy on it. Runners are passed as ``"module:function"`` references so that worker
processes can import them.

Output directory::

    manifest.json         config hash, runner, resolved scenario, package version
    tests/test_00007.json one record per finished test, written atomically the moment it ends
    timing/test_00007.json wall time of the test (and of each strategy's mission, where the
                          runner timed them) and peak RSS of the worker that ran it
    timing.json           those per-test timings gathered, with each strategy's real-time
                          factor (wall clock: varies run to run)
    per_test.csv          tidy table: test, seed, strategy, metric columns
    safety.csv            per test and strategy: the safety figures (ecaaf.sim.safety) and faults
    summary.json          Table 1 with CIs and paired differences (ecaaf.experiments.report),
                          the safety figures and faults over the campaign ("safety")
    table1.txt            Table 1 as text, beside the paper's numbers
    safety.txt            the safety table and, with faults enabled, faults injected vs survived

A rerun with the same arguments skips finished tests; a different configuration (other seed,
city, strategies, runner ...) in the same directory is refused, never mixed. The number of
tests is not part of the hash: asking for more tests extends a finished campaign. Each record
carries a checksum of its content and is checked before reuse
(:mod:`ecaaf.experiments.campaign_store`): an unreadable, malformed or edited record is an
:class:`~ecaaf.errors.InputError` naming the file, or, with ``rerun_invalid``, a test to run again.

Stopping. A test whose run was interrupted (SIGINT, SIGTERM: :mod:`ecaaf.errors`) saves no
record, even when the solver swallowed the signal and the runner returned; the worker processes
are terminated, not waited for, and the next run resumes with exactly the tests not on file.
Pool workers ignore SIGINT (the parent, which gets it too from the terminal, stops them) and exit
when their parent dies. On Dask, a scheduler lost mid-campaign fails the tests it held (Dask
retries a lost worker's on another): the finished records stay, the run ends in one
:class:`CampaignIncomplete` line, a rerun resumes.

Everything but ``timing/`` and ``timing.json`` is byte-identical for the same configuration;
those two hold wall-clock and memory figures (issue 6: peak memory per worker <= 1 GiB), kept
apart so that no measured time enters a record. A worker's peak RSS (``VmHWM``) is the
high-water mark of its process so far, so it covers every test that worker ran before.

:func:`run_campaign` is made of public pieces that several campaigns can share:
:func:`plan_campaign` (every check, the finished records loaded, nothing written), a
:class:`CampaignPlan`'s ``write_manifest``/``save``/``finish``, and :func:`run_test_tasks` (one
process pool or Dask client for any campaigns' tests); :mod:`ecaaf.experiments.sweep` runs a
regime study's configurations through them.
"""

from __future__ import annotations

import asyncio
import hashlib
import importlib
import json
import logging
import multiprocessing
import os
import sys
import time
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ecaaf.config import Scenario, scenario_from_dict
from ecaaf.errors import (
    EcaafError,
    InputError,
    Interrupted,
    acknowledge_stop,
    raise_if_stopped_since,
    stop_signals_received,
    stops_deferred,
)
from ecaaf.experiments.campaign_store import (
    InvalidRecord,
    check_manifest,
    check_out_dir,
    load_record,
    record_path,
    safety_csv,
    seal_record,
    tidy_csv,
)
from ecaaf.experiments.campaign_worker import (
    init_worker,
    numba_threads_in_use,
    threads_per_worker,
    timing_path,
    worker_peak_rss_mib,
    write_timing_summary,
)
from ecaaf.experiments.endpoints import draw_endpoints, mission_endpoints
from ecaaf.experiments.report import build_safety_summary, build_summary, format_safety, format_table1
from ecaaf.io import atomic_write_text
from ecaaf.logs import announce_compilation
from ecaaf.sim.metrics import MissionMetrics

log = logging.getLogger(__name__)

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray

    from ecaaf.world.city import City

DEFAULT_RUNNER = "ecaaf.experiments.runner:run_campaign_test"
FORMAT_VERSION = 3  # 2: records carry a checksum; 3: and the missions' safety figures
RunTest = Callable[[Scenario, int], dict[str, MissionMetrics]]
TIMING_KEY = "timing"
Task = tuple[str, int, str]  # (scenario JSON, test index, runner reference): run_one_test's arguments


class CampaignIncomplete(EcaafError):
    """Some tests raised; the finished ones are saved and a rerun resumes."""


@dataclass(frozen=True)
class CampaignOutcome:
    out_dir: Path
    ran: tuple[int, ...]
    skipped: tuple[int, ...]
    summary: dict[str, Any]
    table_text: str


def dumps(obj: Any) -> str:
    """Canonical JSON (sorted keys, strict: NaN is not allowed)."""
    return json.dumps(obj, sort_keys=True, indent=2, allow_nan=False) + "\n"


def runner_reference(runner: str | Callable[..., Any]) -> str:
    """``"module:function"`` for a runner given as such a string or as a module-level function."""
    if isinstance(runner, str):
        return runner
    ref = f"{runner.__module__}:{runner.__qualname__}"
    if "<" in ref or resolve_runner(ref) is not runner:
        raise InputError(f"runner {ref} is not a module-level function that worker processes can import")
    return ref


def resolve_runner(ref: str) -> RunTest:
    """Import ``module:function``; :class:`InputError` with one line if it does not exist."""
    mod_name, sep, attr = ref.partition(":")
    if not sep or not mod_name or not attr:
        raise InputError(f"runner reference {ref!r} must look like 'package.module:function'")
    try:
        mod = importlib.import_module(mod_name)
    except ImportError as err:
        raise InputError(f"mission runner {ref} is not available: cannot import {mod_name} ({err})") from None
    fn: Any = mod
    for part in attr.split("."):
        fn = getattr(fn, part, None)
        if fn is None:
            raise InputError(f"mission runner {ref} is not available: {mod_name} has no {attr}")
    if not callable(fn):
        raise InputError(f"mission runner {ref} is not callable")
    return fn


def config_hash(scenario: Scenario, runner_ref: str) -> str:
    """SHA-256 of everything that determines a test's result (the test count excluded): the
    resolved scenario (planner and MPC settings included), the runner and the package version."""
    from ecaaf import __version__

    data = scenario.model_dump(mode="json")
    data["campaign"].pop("tests")
    if data["campaign"]["missions_per_city"] == 1:  # the campaigns from before the setting: same hash
        data["campaign"].pop("missions_per_city")
    doc = {"format": FORMAT_VERSION, "runner": runner_ref, "scenario": data, "version": __version__}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


def derive_test_scenario(scenario: Scenario, index: int) -> Scenario:
    """Test ``index``'s scenario: derived seed, its city's free-space endpoints filled in.

    With ``campaign.missions_per_city = N``, test ``index`` is mission ``index % N`` of city
    ``index // N``: the city's seed is drawn for ``index // N`` and the mission's endpoints by
    :func:`city_mission_scenario` (N = 1: test i is city i, as always)."""
    return derive_test_city(scenario, index)[0]


def derive_test_city(scenario: Scenario, index: int) -> tuple[Scenario, City]:
    """Test ``index``'s scenario (:func:`derive_test_scenario`) and the city the endpoints were
    drawn in: the city ``build_city`` gives for that scenario (its endpoints do not enter the
    city), so a caller that flies the test need not build it again."""
    from ecaaf.world import build_city

    city_index = index // scenario.campaign.missions_per_city
    seed = int(scenario.rng("campaign", "test", city_index).integers(0, 2**63 - 1))
    data = scenario.model_dump(mode="json")
    data["seed"] = seed
    data["mission"]["start_m"] = data["mission"]["destination_m"] = None
    derived = scenario_from_dict(data)
    city = build_city(derived)
    return city_mission_scenario(derived, city, index % scenario.campaign.missions_per_city), city


def city_mission_scenario(city_scenario: Scenario, city: City, mission: int) -> Scenario:
    """The scenario of mission ``mission`` (0, 1, ...) in a campaign test's city: its endpoints
    drawn in free street space with ``rng("campaign", "endpoints")`` for mission 0 (the paper's
    campaign) and ``rng("campaign", "endpoints", "mission", k)`` for mission k > 0, written into
    ``mission.start_m/destination_m``. ``city_scenario``: the city's (its derived seed)."""
    cc = city_scenario.campaign
    keys: tuple[str | int, ...] = (
        ("campaign", "endpoints") if mission == 0 else ("campaign", "endpoints", "mission", mission)
    )
    start, dest = draw_endpoints(
        city,
        city_scenario.rng(*keys),
        cc.distance_min_m,
        cc.distance_max_m,
        clearance_m=city_scenario.planning.safety_margin_m,
    )
    data = city_scenario.model_dump(mode="json")
    data["mission"]["start_m"] = [float(v) for v in start]
    data["mission"]["destination_m"] = [float(v) for v in dest]
    return scenario_from_dict(data)


def campaign_test_case(
    scenario: Scenario, index: int
) -> tuple[Scenario, City, NDArray[np.float64], NDArray[np.float64]]:
    """Test ``index``'s (scenario, city, start, destination), as the campaign flies it."""
    derived, city = derive_test_city(scenario, index)
    start, goal = mission_endpoints(derived, city)
    return derived, city, start, goal


def check_strategy_names(scenario: Scenario, where: str = "mission.strategies") -> None:
    """Every strategy the scenario names is registered (:func:`ecaaf.planning.strategies.register_strategy`)."""
    from ecaaf.planning.strategies import known_strategies

    known = known_strategies()
    unknown = [s for s in scenario.mission.strategies if s not in known]
    if unknown:
        raise InputError(f"{where}: unknown strategy {unknown[0]!r}; known: {', '.join(known)}")


def run_one_test(scenario_json: str, index: int, runner_ref: str) -> dict[str, Any]:
    """One test, in a worker: derive its scenario, run the runner, return a JSON-ready record.

    Raises :class:`~ecaaf.errors.Interrupted` instead of returning when a stop signal arrived
    while the test ran (whatever swallowed it on the way: the result may have changed)."""
    t0 = time.perf_counter()
    stops = stop_signals_received()
    scenario = Scenario.model_validate_json(scenario_json)
    ts = derive_test_scenario(scenario, index)
    try:
        result = resolve_runner(runner_ref)(ts, index)
    except Interrupted:
        acknowledge_stop()
        raise
    raise_if_stopped_since(stops)
    timing: dict[str, Any] = {
        "wall_s": time.perf_counter() - t0,
        "worker_peak_rss_mib": worker_peak_rss_mib(),
        "numba_threads": numba_threads_in_use(),
    }
    strategies = list(scenario.mission.strategies)
    if not isinstance(result, dict) or sorted(result) != sorted(strategies):
        got = sorted(result) if isinstance(result, dict) else type(result).__name__
        raise InputError(
            f"runner {runner_ref} returned {got} for test {index}, expected strategies {strategies}"
        )
    metrics, safety = {}, {}
    for s in strategies:
        m = result[s]
        if not isinstance(m, MissionMetrics) or m.strategy != s:
            raise InputError(
                f"runner {runner_ref}: result for {s!r} in test {index} is not its MissionMetrics"
            )
        if m.safety is None:
            raise InputError(
                f"runner {runner_ref}: result for {s!r} in test {index} has no safety figures "
                "(set MissionMetrics.safety with ecaaf.sim.safety.compute_safety)"
            )
        metrics[s] = m.to_dict()
        safety[s] = m.safety.to_dict()
        if m.wall_s is not None:  # the runner timed its missions: per-strategy real-time factors
            timing.setdefault("missions", {})[s] = {"wall_s": float(m.wall_s), "sim_s": float(m.duration_s)}
    assert ts.mission.start_m is not None and ts.mission.destination_m is not None
    record = {
        "test": index,
        "seed": ts.seed,
        "start_m": list(ts.mission.start_m),
        "destination_m": list(ts.mission.destination_m),
        "metrics": metrics,
        "safety": safety,
        TIMING_KEY: timing,  # taken out by the parent into timing/, never written into the record
    }
    n = scenario.campaign.missions_per_city
    if n > 1:  # map reuse: which city, and which of its missions (records of N = 1 as always)
        record["city"], record["mission"] = divmod(index, n)
    return record


def run_test_tasks(tasks: list[Task], workers: int = 1, client: Any = None) -> Iterable[tuple[int, Any]]:
    """Run :func:`run_one_test` on each task; yield ``(position in tasks, record or exception)``
    as tests finish: on Dask through ``client`` (see :func:`connect_dask`), else on a local
    process pool of ``workers`` (in-process for 1). Several campaigns' tasks may share one call."""
    if client is not None:
        yield from _dask_results(client, tasks)
    else:
        yield from _pool_results(tasks, workers)


def _pool_results(tasks: list[Task], workers: int) -> Iterable[tuple[int, Any]]:
    if workers == 1 or len(tasks) <= 1:
        for k, t in enumerate(tasks):
            try:
                yield k, run_one_test(*t)
            except Exception as err:
                yield k, err
        return
    # spawn: no fork of a parent that holds threads (tqdm, Dask); same start method as Dask.
    n = min(workers, len(tasks))
    before = set(multiprocessing.active_children())
    with ProcessPoolExecutor(
        n,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=init_worker,
        initargs=(threads_per_worker(n), os.getpid()),
    ) as pool:
        futures = {pool.submit(run_one_test, *t): k for k, t in enumerate(tasks)}
        try:
            for f in as_completed(futures):
                exc = f.exception()
                yield futures[f], (exc if exc is not None else f.result())
        except BaseException:
            # Stopped (a signal, or the consumer gave up): terminate the workers rather than
            # wait for their tests; a second Ctrl-C must not cut this short.
            with stops_deferred():
                acknowledge_stop()
                pool.shutdown(wait=False, cancel_futures=True)
                _terminate_children(before)
            raise


def _terminate_children(before: set[Any], timeout_s: float = 5.0) -> None:
    """Terminate (SIGTERM) this process's multiprocessing children not in ``before`` and reap them."""
    children = [p for p in multiprocessing.active_children() if p not in before]
    for p in children:
        p.terminate()
    for p in children:
        p.join(timeout_s)


async def _dask_handshake(address: str, timeout_s: float) -> None:
    from distributed.comm import connect

    comm = await connect(address, timeout=timeout_s)
    await comm.close()


def connect_dask(address: str, workers: int, timeout_s: float) -> Any:
    """A Dask client: a process LocalCluster for ``"local"``, else the scheduler at ``address``.

    ``timeout_s`` bounds the whole connection to a scheduler: the TCP connect, the protocol
    handshake (a peer that accepts and never answers would otherwise hang ``Client`` for good)
    and the client's registration."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise InputError("--dask needs the 'distributed' package: pip install 'ecaaf[dask]'") from None
    if address == "local":
        cluster = LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.ERROR,  # the workers' own warnings would break the progress bar
        )
        return Client(cluster)
    deadline = time.monotonic() + timeout_s
    try:
        asyncio.run(asyncio.wait_for(_dask_handshake(address, timeout_s), timeout_s))
        return Client(address, timeout=max(deadline - time.monotonic(), 0.1))
    except ValueError as err:
        raise InputError(f"invalid Dask scheduler address {address!r}: {first_line(err)}") from None
    # Anything else means no usable scheduler there (a non-Dask peer can even answer garbage).
    except Exception as err:
        raise InputError(
            f"cannot reach the Dask scheduler at {address} within {timeout_s:g} s ({type(err).__name__})"
        ) from None


def close_dask(client: Any, timeout_s: float = 10.0) -> None:
    """Close a client of :func:`connect_dask` and the LocalCluster it started, if any, waiting
    at most about ``timeout_s`` each (a lost scheduler must not hang the exit)."""
    cluster = getattr(client, "cluster", None)
    # Closing cancels the client's reconnection to a lost scheduler, which Dask reports as an
    # error with a traceback: the campaign has already said in one line what happened.
    disabled = logging.root.manager.disable
    logging.disable(logging.CRITICAL)
    try:
        for close in (client.close, *((cluster.close,) if cluster is not None else ())):
            try:
                close(timeout=timeout_s)
            except Exception as err:  # a scheduler already gone: nothing left to close there
                log.debug("closing Dask: %s: %s", type(err).__name__, first_line(err))
    finally:
        logging.disable(disabled)


def _dask_results(client: Any, tasks: list[Task]) -> Iterable[tuple[int, Any]]:
    from distributed import as_completed as dask_completed

    futures = {client.submit(run_one_test, *t, pure=False): k for k, t in enumerate(tasks)}
    # A lost scheduler cancels every task: each comes back as that failure, and the campaign
    # says so in one line; the client's own report of it (an ERROR log line) would be a second.
    client_log = logging.getLogger("distributed.client")
    level = client_log.level
    client_log.setLevel(logging.CRITICAL)
    try:
        for f in dask_completed(list(futures)):
            try:
                yield futures[f], f.result()
            except (Exception, asyncio.CancelledError) as err:  # a lost scheduler cancels them
                yield futures[f], err
    except BaseException:
        with stops_deferred():
            acknowledge_stop()
            # Stopping is not news: Dask's warnings about tasks cancelled and workers killed
            # would bury the one line that says why the run ended.
            # The tasks go with the client (close_dask): the scheduler drops what no client
            # wants, a LocalCluster its workers. No cancel call here: with a lost scheduler it
            # would wait for an answer.
            logging.getLogger("distributed").setLevel(logging.CRITICAL)
        raise
    finally:
        client_log.setLevel(level)


@dataclass
class CampaignPlan:
    """A campaign's output directory checked and its finished tests loaded, before any test runs
    (:func:`plan_campaign`); :meth:`save` files each new test, :meth:`finish` the outputs."""

    out_dir: Path
    scenario: Scenario
    runner_ref: str
    config_hash: str
    records: dict[int, dict[str, Any]]
    skipped: tuple[int, ...]
    pending: tuple[int, ...]

    def tasks(self) -> list[Task]:
        """The pending tests as :func:`run_test_tasks` tasks, in test order."""
        sj = self.scenario.model_dump_json()
        return [(sj, i, self.runner_ref) for i in self.pending]

    def write_manifest(self) -> None:
        from ecaaf import __version__

        manifest = {
            "config_hash": self.config_hash,
            "ecaaf_version": __version__,
            "format": FORMAT_VERSION,
            "runner": self.runner_ref,
            "scenario": self.scenario.model_dump(mode="json"),
        }
        atomic_write_text(self.out_dir / "manifest.json", dumps(manifest))

    def save(self, index: int, record: dict[str, Any]) -> None:
        """File test ``index``'s record (from :func:`run_one_test`) atomically, its timing apart."""
        timing = record.pop(TIMING_KEY, None)
        record["config_hash"] = self.config_hash
        seal_record(record)
        atomic_write_text(record_path(self.out_dir, index), dumps(record))
        if timing is not None:
            atomic_write_text(timing_path(self.out_dir, index), dumps({"test": index, **timing}))
        self.records[index] = record

    def finish(self, bootstrap_resamples: int = 0) -> CampaignOutcome:
        """Write ``per_test.csv``, ``summary.json``, ``table1.txt`` and ``timing.json`` from all
        tests' records (every test must be finished)."""
        missing = [i for i in range(self.scenario.campaign.tests) if i not in self.records]
        if missing:
            raise ValueError(f"campaign in {self.out_dir} is missing tests {missing}")
        return _finish(
            self.out_dir, self.scenario, self.records, self.pending, self.skipped, bootstrap_resamples
        )


def plan_campaign(
    scenario: Scenario,
    out_dir: str | Path,
    *,
    tests: int | None = None,
    runner: str | Callable[..., Any] = DEFAULT_RUNNER,
    rerun_invalid: bool = False,
) -> CampaignPlan:
    """Everything :func:`run_campaign` checks before any test runs: the test count, the output
    directory, the runner, the strategy names, the configuration hash against the directory's
    manifest; load and check the finished tests' records and derive the first pending test's
    scenario (a configuration that cannot give endpoints fails here, once). Writes nothing.
    Arguments as for :func:`run_campaign`."""
    if tests is not None:
        if tests < 1:
            raise InputError(f"tests must be >= 1, got {tests}")
        scenario = scenario.model_copy(
            update={"campaign": scenario.campaign.model_copy(update={"tests": tests})}
        )
    out = Path(out_dir)
    check_out_dir(out)
    ref = runner_reference(runner)
    resolve_runner(ref)  # fail here, with one line, before any work
    check_strategy_names(scenario)  # the runner's module may register strategies on import
    chash = config_hash(scenario, ref)
    check_manifest(out, chash, FORMAT_VERSION)
    n = scenario.campaign.tests
    strategies = list(scenario.mission.strategies)
    records: dict[int, dict[str, Any]] = {}
    for i in range(n):
        p = record_path(out, i)
        if p.exists() or p.is_symlink():
            try:
                records[i] = load_record(p, i, chash, strategies)
            except InvalidRecord as err:
                if not rerun_invalid:
                    raise InvalidRecord(
                        f"{err}; delete it, or pass --rerun-invalid to run that test again"
                    ) from None
                log.warning("%s; running that test again", err)
    skipped = tuple(sorted(records))
    pending = tuple(i for i in range(n) if i not in records)
    if pending:
        try:
            derive_test_scenario(scenario, pending[0])
        except InputError as err:
            raise InputError(f"campaign test {pending[0]}: {err}") from None
    return CampaignPlan(out, scenario, ref, chash, records, skipped, pending)


def run_campaign(
    scenario: Scenario | None = None,
    out_dir: str | Path = "campaign-out",
    *,
    tests: int | None = None,
    runner: str | Callable[..., Any] = DEFAULT_RUNNER,
    workers: int = 1,
    dask: str | None = None,
    dask_timeout_s: float = 5.0,
    progress: bool = True,
    bootstrap_resamples: int = 0,
    rerun_invalid: bool = False,
) -> CampaignOutcome:
    """Run (or resume) the Monte Carlo campaign (paper Sec. V-B) and write the outputs above.

    Args:
        scenario: the root scenario; None = the built-in defaults (the paper's campaign: 20
            tests, start-destination distances 200-400 m).
        out_dir: output directory; a rerun there skips the finished tests, a different
            configuration is refused.
        tests: number of tests; None = ``scenario.campaign.tests``. Not part of the
            configuration hash: more tests extend a finished campaign.
        runner: the mission runner, ``"module:function"`` or a module-level function
            ``(scenario, test_index) -> dict[str, MissionMetrics]`` (default:
            :func:`ecaaf.experiments.runner.run_campaign_test`).
        workers: worker processes (or Dask workers with ``dask="local"``).
        dask: None = a local process pool; ``"local"`` = a Dask ``LocalCluster``; else a Dask
            scheduler address (needs the ``dask`` extra).
        dask_timeout_s: how long to wait for the Dask scheduler, s.
        progress: show a progress bar on stderr.
        bootstrap_resamples: > 0 adds percentile-bootstrap CIs to the summary, drawn from
            ``scenario.rng("campaign", "bootstrap")`` (reporting only: records are unaffected).
        rerun_invalid: run again the tests whose records on file are unreadable, malformed or
            fail their checksum (default: such a record is an error naming the file).

    Returns:
        The :class:`CampaignOutcome`: the tests run and reused, the summary (Table 1 per
        strategy with confidence intervals: total distance km, total duration s, mean uplink
        Mbit/s, mean NLoS distance share %; paired differences to Baseline) and its text.
    """
    if scenario is None:
        from ecaaf.config import load_scenario

        scenario = load_scenario()
    if tests is not None and tests < 1:
        raise InputError(f"tests must be >= 1, got {tests}")
    if workers < 1:
        raise InputError(f"workers must be >= 1, got {workers}")
    if bootstrap_resamples < 0:
        raise InputError(f"bootstrap_resamples must be >= 0, got {bootstrap_resamples}")
    plan = plan_campaign(scenario, out_dir, tests=tests, runner=runner, rerun_invalid=rerun_invalid)
    out, n, skipped, pending = plan.out_dir, plan.scenario.campaign.tests, plan.skipped, plan.pending
    client = connect_dask(dask, workers, dask_timeout_s) if dask is not None and pending else None
    if pending:
        announce_compilation()
        log.info(
            "campaign: %d of %d tests to run (%d reused from %s) on %s",
            len(pending),
            n,
            len(skipped),
            out,
            f"Dask ({dask})" if dask is not None else f"{min(workers, len(pending))} worker process(es)",
        )
    plan.write_manifest()
    tasks = plan.tasks()
    failures: list[tuple[int, BaseException]] = []
    from tqdm import tqdm

    bar = tqdm(
        total=n, initial=len(skipped), desc="campaign", unit="test", disable=not progress, file=sys.stderr
    )
    try:
        for k, rec in run_test_tasks(tasks, workers, client):
            i = tasks[k][1]
            if isinstance(rec, BaseException):
                failures.append((i, rec))
                continue
            plan.save(i, rec)
            bar.update(1)
    finally:
        bar.close()
        if client is not None:
            with stops_deferred():
                close_dask(client, dask_timeout_s)
    if failures:
        failures.sort(key=lambda f: f[0])
        first, exc = failures[0]
        raise CampaignIncomplete(
            f"{len(failures)} of {n} tests failed (first: test {first}: {type(exc).__name__}: {first_line(exc)}); "
            f"{len(plan.records)} finished tests are saved in {out / 'tests'}, rerun to resume"
        )
    return plan.finish(bootstrap_resamples)


def _finish(
    out: Path,
    scenario: Scenario,
    records: dict[int, dict[str, Any]],
    ran: tuple[int, ...],
    skipped: tuple[int, ...],
    bootstrap_resamples: int = 0,
) -> CampaignOutcome:
    strategies = list(scenario.mission.strategies)
    ordered = [records[i] for i in sorted(records)]
    atomic_write_text(out / "per_test.csv", tidy_csv(ordered, strategies))
    metrics = [{s: MissionMetrics.from_dict(r["metrics"][s]) for s in strategies} for r in ordered]
    summary = build_summary(
        metrics,
        strategies,
        bootstrap_resamples=bootstrap_resamples,
        rng=scenario.rng("campaign", "bootstrap") if bootstrap_resamples > 0 else None,
    )
    summary["config_hash"] = ordered[0]["config_hash"]
    summary["seed"] = scenario.seed
    summary["safety"] = build_safety_summary(ordered, strategies, scenario)
    atomic_write_text(out / "summary.json", dumps(summary))
    atomic_write_text(out / "safety.csv", safety_csv(ordered, strategies))
    text = format_table1(summary)
    atomic_write_text(out / "table1.txt", text + "\n")
    safety_text = format_safety(summary["safety"])
    atomic_write_text(out / "safety.txt", safety_text + "\n")
    write_timing_summary(out, sorted(records))
    return CampaignOutcome(out, ran, skipped, summary, text + "\n" + safety_text)


def first_line(err: BaseException) -> str:
    """The first line of an exception's message (``"(no message)"`` for an empty one)."""
    text = str(err).strip()
    return text.splitlines()[0] if text else "(no message)"
