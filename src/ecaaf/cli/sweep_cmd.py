"""``ecaaf sweep``: a regime study, the campaign over a list or grid of scenario overrides."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ecaaf.config import load_scenario
from ecaaf.experiments.campaign_worker import available_cores
from ecaaf.io import check_output_dir


def sweep(
    sweep_file: Annotated[
        Path, typer.Argument(help="Sweep TOML: tests = N and a [grid] of field = [values] or [[configs]].")
    ],
    config: Annotated[
        Path | None, typer.Option("--config", "-c", help="Base scenario TOML the overrides apply to.")
    ] = None,
    seed: Annotated[int | None, typer.Option(help="Root seed of the base scenario.")] = None,
    tests: Annotated[
        int | None, typer.Option(min=1, help="Tests per configuration (default: the sweep file's).")
    ] = None,
    workers: Annotated[
        int | None, typer.Option(min=1, help="Parallel worker processes (default: CPU count).")
    ] = None,
    out: Annotated[Path, typer.Option("--out", "-o", help="Output directory (resumable).")] = Path(
        "sweep-out"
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
    table_format: Annotated[
        str, typer.Option("--format", help="csv, or parquet: also sweep.parquet (needs pyarrow).")
    ] = "csv",
    progress: Annotated[bool, typer.Option(help="Show a progress bar over all missions.")] = True,
    rerun_invalid: Annotated[
        bool,
        typer.Option(
            "--rerun-invalid",
            help="Run again the tests whose records are unreadable, malformed or fail their checksum.",
        ),
    ] = False,
) -> None:
    """Run (or resume) one campaign per configuration; write sweep.csv, sweep.png, sweep.json."""
    from ecaaf.experiments import campaign
    from ecaaf.experiments.sweep import run_sweep

    check_output_dir(out)
    outcome = run_sweep(
        sweep_file,
        out,
        base=load_scenario(config, seed=seed),
        tests=tests,
        runner=campaign.DEFAULT_RUNNER,
        workers=workers or available_cores(),
        dask=dask,
        dask_timeout_s=dask_timeout_s,
        progress=progress,
        table_format=table_format,
        rerun_invalid=rerun_invalid,
        check_memory=dask is None or dask == "local",
    )
    typer.echo(outcome.text)
    typer.echo(
        f"sweep: {len(outcome.sweep.configs)} configurations, {outcome.ran} tests run, "
        f"{outcome.reused} reused -> " + ", ".join(str(p) for p in outcome.written)
    )
