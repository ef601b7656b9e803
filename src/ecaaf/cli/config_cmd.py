"""``ecaaf config show|validate``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ecaaf.config import load_scenario, scenario_to_toml

app = typer.Typer(help="Show or validate a scenario config (TOML).", no_args_is_help=True)


@app.command("show")
def show(
    config: Annotated[
        Path | None,
        typer.Option("--config", "-c", help="TOML file; omitted keys take the paper's defaults."),
    ] = None,
    seed: Annotated[int | None, typer.Option(help="Override the root seed.")] = None,
) -> None:
    """Print the resolved scenario as TOML (defaults = the paper's case study)."""
    typer.echo(scenario_to_toml(load_scenario(config, seed=seed)), nl=False)


@app.command("validate")
def validate(file: Annotated[Path, typer.Argument(help="TOML scenario file to check.")]) -> None:
    """Check a config file; on error name the first bad field and its allowed range (exit 2)."""
    from ecaaf.experiments.campaign import check_strategy_names

    scenario = load_scenario(file)
    check_strategy_names(scenario)
    typer.echo(f"{file}: valid")
