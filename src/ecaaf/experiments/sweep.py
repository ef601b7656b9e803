"""Regime studies: the Monte Carlo campaign (paper Sec. V-B) over a set of scenario overrides.

A sweep file (TOML) names the configurations, either as a grid, the cartesian product of value
lists (the last field varies fastest), or as a list of override tables::

    tests = 20                          # per configuration (default: the base's campaign.tests)
    title = "BS array and UAV antenna"  # optional: the figure's title
    [grid]
    "radio.bs_elements_vertical" = [1, 4, 8]
    "uav.antenna" = ["isotropic", "directional"]

    # or, instead of [grid]:
    [[configs]]
    name = "single element"             # optional; default: the overrides, "bs_elements_vertical=1"
    "radio.bs_elements_vertical" = 1

A field is named by its dotted path in the Scenario (``ecaaf config show`` lists them); TOML's
unquoted dotted keys and sub-tables (``[grid.radio]``) name the same field. Each configuration is
the base scenario with its overrides and ``campaign.tests`` = the sweep's ``tests``. Every
configuration is validated before any mission flies: an unknown field, a value out of its
range, an empty grid, a grid value that is not a list or two configurations that are the same
scenario (same configuration hash) end in one :class:`~ecaaf.errors.ConfigError` line naming it.

Each configuration runs as a campaign (:mod:`ecaaf.experiments.campaign`: same records, same
hash, same outputs as ``run_campaign`` with the same scenario), all configurations' tests on one
process pool or one Dask client. Output directory::

    configs/<slug>-<hash12>/  one campaign directory per configuration, named by its overrides
                              and the first 12 hex digits of its configuration hash: a rerun
                              reuses every finished test record, like ``ecaaf campaign``
    sweep.csv                 the tidy table below (sweep.parquet too with table_format="parquet")
    sweep.png                 the paired differences vs Baseline (:mod:`ecaaf.plots.sweep`)
    sweep.json                provenance: the sweep file, the base scenario, each configuration's
                              overrides, hash and directory, the runner and version; written
                              last, so that it marks a complete sweep (removed while tests run)

The table has one row per configuration x strategy: the configuration's name and hash, the
resolved value of every swept field, the test and arrival counts, the Table 1 columns (total
distance km and duration s over the tests, mean uplink Mbit/s and NLoS distance ratio %, each
with its t-based 95 % CI, :mod:`ecaaf.experiments.report`), the onboard share (mean
``local_mode_share_pct``, % of flight time on onboard SLAM) and the paired differences of those
five columns vs Baseline (``diff_*``; empty for Baseline itself). CIs need >= 2 tests (else
empty). Floats are written as exact round-trip reprs; everything but ``configs/*/timing*`` is
byte-identical for the same sweep.
"""

from __future__ import annotations

import csv
import difflib
import hashlib
import io
import itertools
import json
import logging
import re
import sys
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import BaseModel

from ecaaf.config import Scenario, scenario_from_dict
from ecaaf.config.resources import check_scenario_memory
from ecaaf.errors import ConfigError, EcaafError, InputError, stops_deferred
from ecaaf.experiments.campaign import (
    DEFAULT_RUNNER,
    CampaignIncomplete,
    CampaignOutcome,
    CampaignPlan,
    Task,
    close_dask,
    config_hash,
    connect_dask,
    dumps,
    first_line,
    plan_campaign,
    resolve_runner,
    run_test_tasks,
    runner_reference,
)
from ecaaf.experiments.report import TABLE1_COLUMNS, paired_difference
from ecaaf.io import atomic_write, atomic_write_text, check_output_dir
from ecaaf.logs import announce_compilation

log = logging.getLogger(__name__)

FORMAT_VERSION = 1
REFERENCE = "baseline"
TABLE_FORMATS = ("csv", "parquet")
SWEEP_KEYS = ("tests", "title", "grid", "configs")
#: The onboard share: the metric and its table column.
ONBOARD_METRIC = "local_mode_share_pct"
ONBOARD_COLUMN = "mean_local_mode_share_pct"
#: Columns with a value and a 95 % CI, per strategy; each has a ``diff_`` twin vs Baseline.
ESTIMATE_COLUMNS: tuple[str, ...] = (*(c for c, *_ in TABLE1_COLUMNS), ONBOARD_COLUMN)


@dataclass(frozen=True)
class SweepConfig:
    """One configuration: its overrides (dotted path -> value, as given) on the base scenario."""

    name: str
    overrides: dict[str, Any]
    scenario: Scenario
    config_hash: str
    slug: str  # its campaign directory under configs/

    def value(self, path: str) -> Any:
        """The resolved scenario's value of the field at the dotted ``path`` (JSON form)."""
        v: Any = self.scenario.model_dump(mode="json")
        for part in path.split("."):
            v = v[part]
        return v


@dataclass(frozen=True)
class Sweep:
    """A validated sweep (:func:`load_sweep`): nothing has run, nothing is written."""

    tests: int
    title: str
    axes: tuple[str, ...]  # the swept fields, in order of first appearance: the table's columns
    configs: tuple[SweepConfig, ...]
    base: Scenario
    runner_ref: str
    spec: dict[str, Any]  # the sweep as given (file contents or mapping)
    source: dict[str, Any] | None  # the file: path, sha256 and text; None for a mapping
    origin: str  # how messages name it: the file's name, or "sweep"


@dataclass(frozen=True)
class SweepOutcome:
    out_dir: Path
    sweep: Sweep
    campaigns: tuple[CampaignOutcome, ...]  # one per configuration, in sweep order
    rows: list[dict[str, Any]]
    columns: tuple[str, ...]
    ran: int  # tests run by this call
    reused: int  # finished tests found on disk
    written: tuple[Path, ...]
    text: str


# --------------------------------------------------------------------------------------------
# Reading and validating a sweep


def read_sweep_file(path: str | Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """The sweep file's contents and its provenance (path, SHA-256, text)."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"sweep file not found: {p}")
    raw = p.read_bytes()
    try:
        text = raw.decode("utf-8")
        spec = tomllib.loads(text)
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise InputError(f"{p}: not valid TOML: {err}") from None
    return spec, {"path": str(p), "sha256": hashlib.sha256(raw).hexdigest(), "text": text}


def load_sweep(
    sweep: str | Path | Mapping[str, Any],
    base: Scenario | None = None,
    *,
    tests: int | None = None,
    runner: str | Callable[..., Any] = DEFAULT_RUNNER,
) -> Sweep:
    """Parse and validate a sweep: every configuration's scenario is built and checked here.

    Args:
        sweep: a sweep TOML file (module docstring) or its contents as a mapping.
        base: the scenario the overrides apply to; None = the built-in defaults.
        tests: tests per configuration; None = the sweep's ``tests``, else ``base.campaign.tests``.
        runner: the mission runner (as for :func:`ecaaf.experiments.campaign.run_campaign`).

    Returns:
        The :class:`Sweep`, its configurations in order (grid: the last field varies fastest).

    Raises:
        ConfigError: one line naming the sweep, the configuration and the bad field or value.
        InputError: an unreadable sweep file or an unknown runner.
    """
    if base is None:
        from ecaaf.config import load_scenario

        base = load_scenario()
    source: dict[str, Any] | None = None
    if isinstance(sweep, str | Path):
        spec, source = read_sweep_file(sweep)
        where = Path(sweep).name
    else:
        spec, where = dict(sweep), "sweep"
    ref = runner_reference(runner)
    resolve_runner(ref)
    unknown = [k for k in spec if k not in SWEEP_KEYS]
    if unknown:
        raise ConfigError(f"{where}: unknown key {unknown[0]!r} (a sweep has {', '.join(SWEEP_KEYS)})")
    n = _tests(spec, tests, base, where)
    title = spec.get("title", "")
    if not isinstance(title, str):
        raise ConfigError(f"{where}: title must be a string, got {title!r}")
    if ("grid" in spec) == ("configs" in spec):
        raise ConfigError(f"{where}: give either a [grid] table or a [[configs]] list (exactly one)")
    named = _grid(spec["grid"], where) if "grid" in spec else _configs(spec["configs"], where)
    axes: list[str] = []
    for _, overrides in named:
        axes += [p for p in overrides if p not in axes]
    configs: list[SweepConfig] = []
    seen: dict[str, str] = {}
    for name, overrides in named:
        scenario = _configured(base, overrides, n, f"{where}: configuration {name!r}")
        chash = config_hash(scenario, ref)
        if chash in seen:
            raise ConfigError(
                f"{where}: configurations {seen[chash]!r} and {name!r} are the same scenario "
                f"(configuration hash {chash[:12]}); remove one"
            )
        if name in seen.values():
            raise ConfigError(f"{where}: two configurations are named {name!r}")
        seen[chash] = name
        configs.append(SweepConfig(name, overrides, scenario, chash, f"{_slug(name)}-{chash[:12]}"))
    return Sweep(n, title, tuple(axes), tuple(configs), base, ref, spec, source, where)


def _tests(spec: Mapping[str, Any], tests: int | None, base: Scenario, where: str) -> int:
    if tests is not None:
        value: Any = tests
        origin = "tests"
    else:
        value = spec.get("tests", base.campaign.tests)
        origin = f"{where}: tests"
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ConfigError(f"{origin} must be an integer >= 1, got {value!r}")
    return value


def _grid(grid: Any, where: str) -> list[tuple[str, dict[str, Any]]]:
    if not isinstance(grid, dict):
        raise ConfigError(f"{where}: grid must be a table of field = [values], got {type(grid).__name__}")
    axes = _flatten(grid, f"{where}: grid")
    if not axes:
        raise ConfigError(f"{where}: grid is empty; give at least one field = [values]")
    for path, values in axes.items():
        if not isinstance(values, list):
            raise ConfigError(f"{where}: grid: {path} must be a list of values, got {values!r}")
        if not values:
            raise ConfigError(f"{where}: grid: {path} has no values")
    short = _short_names(list(axes))
    out = []
    for combo in itertools.product(*axes.values()):
        overrides = dict(zip(axes, combo, strict=True))
        out.append((_describe(overrides, short), overrides))
    return out


def _configs(configs: Any, where: str) -> list[tuple[str, dict[str, Any]]]:
    if not isinstance(configs, list) or not all(isinstance(c, dict) for c in configs):
        raise ConfigError(f"{where}: configs must be a list of tables ([[configs]])")
    if not configs:
        raise ConfigError(f"{where}: configs is empty; give at least one [[configs]] table")
    flat = []
    for k, entry in enumerate(configs):
        entry = dict(entry)
        name = entry.pop("name", None)
        if name is not None and (not isinstance(name, str) or not name.strip()):
            raise ConfigError(f"{where}: configs[{k}]: name must be a non-empty string, got {name!r}")
        flat.append((name, _flatten(entry, f"{where}: configs[{k}]")))
    short = _short_names(list(dict.fromkeys(p for _, o in flat for p in o)))
    return [(name if name is not None else _describe(o, short), o) for name, o in flat]


def _flatten(table: Mapping[str, Any], where: str, prefix: tuple[str, ...] = ()) -> dict[str, Any]:
    """Dotted path -> value; a table under a section's name is that section's fields."""
    out: dict[str, Any] = {}
    for key, value in table.items():
        path = (*prefix, *str(key).split("."))
        is_section = _resolve(path, where)
        if isinstance(value, dict) and is_section:
            items = _flatten(value, where, path).items()
        elif is_section:
            raise ConfigError(f"{where}: {'.'.join(path)} is a section; name one of its fields")
        else:
            items = {".".join(path): value}.items()
        for p, v in items:
            if p in out:
                raise ConfigError(f"{where}: {p} is given twice")
            if p == "campaign.tests":
                raise ConfigError(
                    f"{where}: campaign.tests is the sweep's `tests`, not a per-configuration field"
                )
            out[p] = v
    return out


def _resolve(path: Sequence[str], where: str) -> bool:
    """Check that the dotted ``path`` names a Scenario field; True when it is a section."""
    model: type[BaseModel] = Scenario
    for k, part in enumerate(path):
        fields = model.model_fields
        if part not in fields:
            full = ".".join(path)
            close = difflib.get_close_matches(full, _leaf_paths(Scenario), n=1, cutoff=0.75)
            prefix = ".".join(path[:k])
            hint = (
                f"; did you mean {close[0]}?"
                if close
                else f"; {prefix} has {', '.join(fields)}"
                if prefix
                else f"; the sections are {', '.join(f for f in fields if f != 'seed')} (and seed)"
            )
            raise ConfigError(f"{where}: unknown field {full}{hint}")
        ann = fields[part].annotation
        section = isinstance(ann, type) and issubclass(ann, BaseModel)
        if k < len(path) - 1:
            if not section:
                raise ConfigError(
                    f"{where}: unknown field {'.'.join(path)} ({'.'.join(path[: k + 1])} has no fields)"
                )
            model = ann  # type: ignore[assignment]
        else:
            return section
    return True  # the empty path: the Scenario itself


def _leaf_paths(model: type[BaseModel], prefix: str = "") -> list[str]:
    out = []
    for name, info in model.model_fields.items():
        ann = info.annotation
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            out += _leaf_paths(ann, f"{prefix}{name}.")
        else:
            out.append(f"{prefix}{name}")
    return out


def _configured(base: Scenario, overrides: Mapping[str, Any], tests: int, where: str) -> Scenario:
    data = base.model_dump(mode="json")
    for path, value in overrides.items():
        *parents, leaf = path.split(".")
        d = data
        for p in parents:
            d = d[p]
        d[leaf] = value
    data["campaign"]["tests"] = tests
    try:
        return scenario_from_dict(data)
    except ConfigError as err:
        raise ConfigError(f"{where}: {err}") from None


def _short_names(paths: Sequence[str]) -> dict[str, str]:
    """Each dotted path's shortest dotted suffix that no other path ends with."""
    out = {}
    for p in paths:
        parts = p.split(".")
        for k in range(len(parts) - 1, -1, -1):
            suffix = ".".join(parts[k:])
            if not any(q != p and (q == suffix or q.endswith("." + suffix)) for q in paths):
                out[p] = suffix
                break
        else:
            out[p] = p
    return out


def _describe(overrides: Mapping[str, Any], short: Mapping[str, str]) -> str:
    if not overrides:
        return "base"
    return ", ".join(f"{short[p]}={value_text(v)}" for p, v in overrides.items())


def value_text(v: Any) -> str:
    """A swept value as text: strings as they are, anything else as compact JSON."""
    return v if isinstance(v, str) else json.dumps(v, separators=(",", ":"))


def _slug(name: str) -> str:
    s = re.sub(r"[^A-Za-z0-9._=+-]+", "_", name.replace(", ", "+")).strip("._")
    return (s or "config")[:80]


# --------------------------------------------------------------------------------------------
# Running


def run_sweep(
    sweep: str | Path | Mapping[str, Any],
    out_dir: str | Path = "sweep-out",
    *,
    base: Scenario | None = None,
    tests: int | None = None,
    runner: str | Callable[..., Any] = DEFAULT_RUNNER,
    workers: int = 1,
    dask: str | None = None,
    dask_timeout_s: float = 5.0,
    progress: bool = True,
    table_format: str = "csv",
    rerun_invalid: bool = False,
    check_memory: bool = True,
) -> SweepOutcome:
    """Run (or resume) a regime study: one campaign per configuration; write the outputs above.

    Args:
        sweep: a sweep TOML file or its contents as a mapping (module docstring).
        out_dir: output directory; a rerun there reuses every finished test of every
            configuration (a different sweep may share it: configurations are kept apart by
            their hash, the table, figure and ``sweep.json`` are the last sweep's).
        base: the scenario the overrides apply to; None = the built-in defaults.
        tests: tests per configuration; None = the sweep's ``tests`` (else ``base.campaign.tests``).
        runner: the mission runner, as for :func:`ecaaf.experiments.campaign.run_campaign`.
        workers: worker processes (or Dask workers with ``dask="local"``), shared by all
            configurations' tests.
        dask: None = a local process pool; ``"local"`` = a Dask ``LocalCluster``; else a Dask
            scheduler address (needs the ``dask`` extra).
        dask_timeout_s: how long to wait for the Dask scheduler, s.
        progress: a progress bar over all missions (tests x strategies) on stderr.
        table_format: ``"csv"``, or ``"parquet"`` for a ``sweep.parquet`` beside ``sweep.csv``
            (needs pyarrow; checked before any work).
        rerun_invalid: run again the tests whose records on file are unreadable, malformed or
            fail their checksum (default: such a record is an error naming the file).
        check_memory: refuse, before any work, a sweep whose largest configuration's grids
            would not fit ``workers`` times in the memory cap (:mod:`ecaaf.config.resources`);
            off for a remote Dask scheduler, whose workers are other machines.

    Returns:
        The :class:`SweepOutcome`: per configuration its campaign outcome (Table 1 summary),
        the table's rows and columns, the tests run and reused, the files written and a text
        summary of the paired differences vs Baseline.

    Raises:
        ConfigError, InputError: bad input, one line, before any mission flies.
        CampaignIncomplete: some tests raised; the finished ones are saved, a rerun resumes.
    """
    if workers < 1:
        raise InputError(f"workers must be >= 1, got {workers}")
    if table_format not in TABLE_FORMATS:
        raise InputError(f"unknown table format {table_format!r}; choose one of {', '.join(TABLE_FORMATS)}")
    if table_format == "parquet":
        from ecaaf.sim.trace import parquet_available

        if not parquet_available():
            raise InputError(
                "a Parquet table needs pyarrow: pip install 'ecaaf[parquet]' (or use --format csv)"
            )
    out = check_output_dir(out_dir)
    plan = load_sweep(sweep, base, tests=tests, runner=runner)
    campaigns: list[CampaignPlan] = []
    for c in plan.configs:
        try:
            campaigns.append(
                plan_campaign(
                    c.scenario, out / "configs" / c.slug, runner=plan.runner_ref, rerun_invalid=rerun_invalid
                )
            )
        except EcaafError as err:
            raise type(err)(f"{plan.origin}: configuration {c.name!r}: {err}") from None
    if check_memory:
        from ecaaf.config.resources import estimate_mission_memory

        n_tasks = sum(len(p.pending) for p in campaigns)
        if n_tasks:
            largest = max(plan.configs, key=lambda c: estimate_mission_memory(c.scenario).total_bytes)
            check_scenario_memory(
                largest.scenario,
                f"{plan.origin}: configuration {largest.name!r}",
                missions=min(workers, n_tasks),
            )
    reused = sum(len(p.skipped) for p in campaigns)
    # Test-major order: a sweep stopped early has about as many tests of every configuration.
    tasks: list[Task] = []
    owner: list[int] = []
    per_config = [p.tasks() for p in campaigns]
    for k in range(max((len(t) for t in per_config), default=0)):
        for ci, t in enumerate(per_config):
            if k < len(t):
                tasks.append(t[k])
                owner.append(ci)
    client = connect_dask(dask, workers, dask_timeout_s) if dask is not None and tasks else None
    if tasks:
        announce_compilation()
        log.info(
            "sweep: %d configurations x %d tests: %d tests to run (%d reused from %s) on %s",
            len(campaigns),
            plan.tests,
            len(tasks),
            reused,
            out,
            f"Dask ({dask})" if dask is not None else f"{min(workers, len(tasks))} worker process(es)",
        )
    (out / "sweep.json").unlink(missing_ok=True)  # the completion mark goes until the sweep completes
    for p in campaigns:
        p.write_manifest()
    failures: list[tuple[int, int, BaseException]] = []
    strategies = [len(p.scenario.mission.strategies) for p in campaigns]
    from tqdm import tqdm

    bar = tqdm(
        total=plan.tests * sum(strategies),
        initial=sum(len(p.skipped) * k for p, k in zip(campaigns, strategies, strict=True)),
        desc="sweep",
        unit="mission",
        disable=not progress,
        file=sys.stderr,
    )
    try:
        for k, rec in run_test_tasks(tasks, workers, client):
            ci, i = owner[k], tasks[k][1]
            if isinstance(rec, BaseException):
                failures.append((ci, i, rec))
                continue
            campaigns[ci].save(i, rec)
            bar.update(strategies[ci])
    finally:
        bar.close()
        if client is not None:
            with stops_deferred():
                close_dask(client, dask_timeout_s)
    if failures:
        failures.sort(key=lambda f: (f[0], f[1]))
        ci, i, exc = failures[0]
        raise CampaignIncomplete(
            f"{len(failures)} of {len(plan.configs) * plan.tests} tests failed (first: configuration "
            f"{plan.configs[ci].name!r} test {i}: {type(exc).__name__}: {first_line(exc)}); the "
            f"finished tests are saved in {out / 'configs'}, rerun to resume"
        )
    outcomes = tuple(p.finish() for p in campaigns)
    rows, columns = sweep_table(plan, campaigns, outcomes)
    written = _write_outputs(out, plan, rows, columns, table_format)
    text = format_sweep(rows, plan.tests)
    return SweepOutcome(out, plan, outcomes, rows, columns, len(tasks), reused, written, text)


# --------------------------------------------------------------------------------------------
# The table, the text summary and the files


def sweep_table(
    sweep: Sweep, campaigns: Sequence[CampaignPlan], outcomes: Sequence[CampaignOutcome]
) -> tuple[list[dict[str, Any]], tuple[str, ...]]:
    """The tidy table's rows (one per configuration x strategy) and its columns (module doc)."""
    est_cols = [x for c in ESTIMATE_COLUMNS for x in (c, f"{c}_ci_low", f"{c}_ci_high")]
    columns = (
        "config",
        "config_hash",
        *sweep.axes,
        "strategy",
        "tests",
        "arrived",
        "missions_with_collisions",
        *est_cols,
        *(f"diff_{c}" for c in est_cols),
    )
    rows = []
    for cfg, plan, outcome in zip(sweep.configs, campaigns, outcomes, strict=True):
        summary = outcome.summary
        ref = summary["reference"]
        records = [plan.records[i] for i in sorted(plan.records)]

        def onboard(strategy: str, records: list[dict[str, Any]] = records) -> list[float]:
            return [float(r["metrics"][strategy][ONBOARD_METRIC]) for r in records]

        for s in summary["strategies"]:
            t1 = summary["table1"][s]
            row: dict[str, Any] = {"config": cfg.name, "config_hash": cfg.config_hash}
            row.update({a: cfg.value(a) for a in sweep.axes})
            row.update(
                strategy=s,
                tests=summary["tests"],
                arrived=t1["arrived"],
                missions_with_collisions=t1["missions_with_collisions"],
            )
            est = {c: t1[c] for c, *_ in TABLE1_COLUMNS}
            est[ONBOARD_COLUMN] = summary["metric_means"][s][ONBOARD_METRIC]
            diff: dict[str, Any] = {}
            if ref is not None and s != ref:
                diff = dict(summary["paired_vs_reference"][s])
                diff[ONBOARD_COLUMN] = paired_difference(onboard(s), onboard(ref)).to_dict()
            for c in ESTIMATE_COLUMNS:
                for prefix, source in (("", est), ("diff_", diff)):
                    e = source.get(c)
                    row[f"{prefix}{c}"] = None if e is None else e["value"]
                    row[f"{prefix}{c}_ci_low"] = None if e is None else e["ci_low"]
                    row[f"{prefix}{c}_ci_high"] = None if e is None else e["ci_high"]
            rows.append({c: row[c] for c in columns})
    return rows, columns


def table_csv(rows: Sequence[Mapping[str, Any]], columns: Sequence[str]) -> str:
    """CSV text: empty for None, exact reprs for floats, compact JSON for lists."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow([_cell(r[c]) for c in columns])
    return buf.getvalue()


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return value_text(v)


def _write_parquet(path: Path, rows: Sequence[Mapping[str, Any]], columns: Sequence[str]) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    data = {}
    for c in columns:
        values = [r[c] for r in rows]
        present = [v for v in values if v is not None]
        numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in present)
        if numeric:  # an estimate column without any CI (one test) is all None: still a float
            kind = pa.int64() if present and all(isinstance(v, int) for v in present) else pa.float64()
            data[c] = pa.array(values, type=kind)
        elif all(isinstance(v, str) for v in present):
            data[c] = pa.array(values, type=pa.string())
        else:
            data[c] = pa.array([None if v is None else value_text(v) for v in values], type=pa.string())
    table = pa.table(data)
    atomic_write(path, lambda fh: pq.write_table(table, fh))


def _write_outputs(
    out: Path, sweep: Sweep, rows: list[dict[str, Any]], columns: tuple[str, ...], table_format: str
) -> tuple[Path, ...]:
    from ecaaf import __version__
    from ecaaf.plots.sweep import save_sweep_png

    written = [out / "sweep.csv"]
    atomic_write_text(written[0], table_csv(rows, columns))
    parquet = out / "sweep.parquet"
    if table_format == "parquet":
        _write_parquet(parquet, rows, columns)
        written.append(parquet)
    else:
        parquet.unlink(missing_ok=True)  # a stale table of an earlier sweep must not stay beside this one
    figure = out / "sweep.png"
    labels = [c.name for c in sweep.configs]
    groups = [value_text(c.value(sweep.axes[0])) for c in sweep.configs] if sweep.axes else None
    save_sweep_png(
        rows,
        figure,
        configs=labels,
        groups=groups,
        reference=REFERENCE,
        tests=sweep.tests,
        title=sweep.title or default_title(sweep),
    )
    written.append(figure)
    provenance = {
        "format": FORMAT_VERSION,
        "ecaaf_version": __version__,
        "title": sweep.title,
        "sweep_file": sweep.source,
        "sweep": json.loads(json.dumps(sweep.spec, default=str)),
        "tests": sweep.tests,
        "runner": sweep.runner_ref,
        "reference": REFERENCE,
        "base_scenario": sweep.base.model_dump(mode="json"),
        "axes": list(sweep.axes),
        "configurations": [
            {
                "name": c.name,
                "overrides": c.overrides,
                "config_hash": c.config_hash,
                "dir": f"configs/{c.slug}",
                "strategies": list(c.scenario.mission.strategies),
            }
            for c in sweep.configs
        ],
        "columns": list(columns),
        "files": [p.name for p in written],
    }
    atomic_write_text(out / "sweep.json", dumps(provenance))  # last: marks the sweep complete
    written.append(out / "sweep.json")
    return tuple(written)


def default_title(sweep: Sweep) -> str:
    over = " x ".join(sweep.axes) if sweep.axes else "the base scenario"
    return f"Regime study over {over}: {len(sweep.configs)} configurations, {sweep.tests} tests each"


_TEXT_COLUMNS = (
    ("total_duration_s", "d duration s", 0),
    ("mean_uplink_mbps", "d uplink Mbit/s", 2),
    ("mean_nlos_distance_ratio_pct", "d NLoS pp", 1),
    (ONBOARD_COLUMN, "d onboard pp", 1),
)


def format_sweep(rows: Sequence[Mapping[str, Any]], tests: int) -> str:
    """Text: per configuration and strategy the paired differences vs Baseline [95 % CI]."""
    lines = [
        f"Paired differences vs {REFERENCE} over {tests} tests per configuration (totals x n), value [95% CI]"
    ]
    width = max([len("configuration"), *(len(str(r["config"])) for r in rows)])
    head = f"{'configuration':{width}s} {'strategy':10s} " + " ".join(
        f"{h:>24s}" for _, h, _ in _TEXT_COLUMNS
    )
    lines.append(head + "  arrived")
    for r in rows:
        if r[f"diff_{_TEXT_COLUMNS[0][0]}"] is None:
            continue
        cells = [f"{_estimate_text(r, f'diff_{c}', d):>24s}" for c, _, d in _TEXT_COLUMNS]
        lines.append(
            f"{r['config']:{width}s} {r['strategy']:10s} "
            + " ".join(cells)
            + f"  {r['arrived']}/{r['tests']}"
        )
    return "\n".join(lines)


def _estimate_text(row: Mapping[str, Any], col: str, digits: int) -> str:
    def num(x: float) -> str:
        return f"{round(x, digits) + 0.0:.{digits}f}"

    v = num(row[col])
    if row[f"{col}_ci_low"] is None:
        return v
    return f"{v} [{num(row[f'{col}_ci_low'])}, {num(row[f'{col}_ci_high'])}]"
