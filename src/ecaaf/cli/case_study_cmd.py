"""``ecaaf case-study``: the paper's case study (Sec. V-A): one city, three strategies."""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer

from ecaaf.config import load_scenario
from ecaaf.io import check_output_dir


class AnimationFormat(StrEnum):
    gif = "gif"
    mp4 = "mp4"


def case_study(
    seed: Annotated[int | None, typer.Option(help="Root seed (default: the config's).")] = None,
    config: Annotated[Path | None, typer.Option("--config", "-c", help="Scenario TOML.")] = None,
    out: Annotated[Path, typer.Option("--out", "-o", help="Output directory.")] = Path("out/case-study"),
    trace_format: Annotated[
        str, typer.Option("--format", help="Trace file format: csv, or parquet (needs pyarrow).")
    ] = "csv",
    animate: Annotated[
        AnimationFormat | None,
        typer.Option(
            help="Also write mission_<strategy>.gif|mp4, an animation of each mission (mp4 needs ffmpeg)."
        ),
    ] = None,
    map_path: Annotated[
        Path | None,
        typer.Option(
            "--map",
            help="Start every mission from a saved map (map reuse): a map file, or a directory of "
            "map_<strategy>.npz (a --save-maps case study's --out). It must be of this city.",
        ),
    ] = None,
    save_maps: Annotated[
        bool,
        typer.Option(
            "--save-maps", help="Also write map_<strategy>.npz, each mission's final map, into --out."
        ),
    ] = False,
) -> None:
    """Fly Baseline, ECAAF and GlobeMap through one city; print the table, write figures and traces."""
    from ecaaf.config.resources import check_scenario_memory
    from ecaaf.experiments.campaign import check_strategy_names
    from ecaaf.experiments.case_study import load_prior_maps, run_case_study

    check_output_dir(out)
    if animate is not None:
        from ecaaf.plots.animation import check_animation_format

        check_animation_format(animate.value)  # before the missions: mp4 without ffmpeg fails at once
    scenario = load_scenario(config, seed=seed)
    check_strategy_names(scenario)
    # Read and checked whole before anything flies; the city is checked when it is built.
    prior = None if map_path is None else load_prior_maps(map_path, scenario.mission.strategies)
    # The case study prepares every strategy's mission before the first flies.
    check_scenario_memory(scenario, "the case study", missions=len(scenario.mission.strategies))
    cs = run_case_study(scenario, out, trace_format=trace_format, prior_maps=prior, save_maps=save_maps)
    typer.echo(
        f"case study, seed {scenario.seed}: start {tuple(round(float(v), 1) for v in cs.start_m)}, destination "
        f"{tuple(round(float(v), 1) for v in cs.destination_m)}, serving BS{cs.serving_bs}"
    )
    typer.echo(cs.table())
    for path in cs.written:
        typer.echo(f"wrote {path}")
    if animate is not None:
        from ecaaf.experiments.case_study import write_animations

        for path in write_animations(cs, out, animate.value):
            typer.echo(f"wrote {path}")
