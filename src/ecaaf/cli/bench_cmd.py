"""``ecaaf bench [NAME ...]``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer


def bench(
    names: Annotated[list[str] | None, typer.Argument(help="Benchmarks to run (default: all).")] = None,
    repeats: Annotated[
        int, typer.Option(min=1, max=1000, help="Timed rounds per case (median reported).")
    ] = 7,
    json_out: Annotated[Path | None, typer.Option("--json", help="Write results as JSON.")] = None,
    list_only: Annotated[bool, typer.Option("--list", help="List benchmarks and exit.")] = False,
) -> None:
    """Run benchmarks: medians over repeats, peers side by side in the same run."""
    from ecaaf.bench.harness import available, run_benchmarks

    if list_only:
        for name, desc in available().items():
            typer.echo(f"{name:20s} {desc}")
        return
    run_benchmarks(names, repeats, json_out)
