"""``ecaaf campaign``: the paper's Sec. V-B Monte Carlo campaign and its Table 1."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ecaaf.config import load_scenario
from ecaaf.experiments.campaign_worker import available_cores
from ecaaf.io import check_output_dir


def campaign(
    tests: Annotated[
        int | None, typer.Option(min=1, help="Number of tests (default: the config's, paper: 20).")
    ] = None,
    seed: Annotated[int | None, typer.Option(help="Root seed (default: the config's).")] = None,
    config: Annotated[Path | None, typer.Option("--config", "-c", help="Scenario TOML.")] = None,
    workers: Annotated[
        int | None, typer.Option(min=1, help="Parallel worker processes (default: CPU count).")
    ] = None,
    out: Annotated[Path, typer.Option("--out", "-o", help="Output directory (resumable).")] = Path(
        "campaign-out"
    ),
    dask: Annotated[
        str | None,
        typer.Option(help="Run on Dask: a scheduler address, or 'local' for a LocalCluster."),
    ] = None,
    dask_timeout_s: Annotated[
        float,
        typer.Option(
            min=0.1, help="Seconds the connection to the Dask scheduler may take, handshake included."
        ),
    ] = 5.0,
    progress: Annotated[bool, typer.Option(help="Show a progress bar.")] = True,
    bootstrap: Annotated[
        int, typer.Option(min=0, help="Also give percentile-bootstrap CIs with this many resamples.")
    ] = 0,
    rerun_invalid: Annotated[
        bool,
        typer.Option(
            "--rerun-invalid",
            help="Run again the tests whose records are unreadable, malformed or fail their checksum "
            "(default: such a record is an error naming the file).",
        ),
    ] = False,
) -> None:
    """Run (or resume) the Monte Carlo campaign; print Table 1 beside the paper's numbers."""
    from ecaaf.config.resources import check_scenario_memory
    from ecaaf.experiments.campaign import DEFAULT_RUNNER, run_campaign

    check_output_dir(out)
    scenario = load_scenario(config, seed=seed)
    n_workers = workers or available_cores()
    if dask is None or dask == "local":  # a remote scheduler's workers are other machines
        n_tests = tests or scenario.campaign.tests
        check_scenario_memory(scenario, "the campaign", missions=min(n_workers, n_tests))
    outcome = run_campaign(
        scenario,
        out,
        tests=tests,
        runner=DEFAULT_RUNNER,
        workers=n_workers,
        dask=dask,
        dask_timeout_s=dask_timeout_s,
        progress=progress,
        bootstrap_resamples=bootstrap,
        rerun_invalid=rerun_invalid,
    )
    typer.echo(outcome.table_text)
    typer.echo(
        f"campaign: {len(outcome.ran)} tests run, {len(outcome.skipped)} reused -> "
        f"{out / 'summary.json'}, {out / 'per_test.csv'}"
    )
