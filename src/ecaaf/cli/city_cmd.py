"""``ecaaf city``: generate (or import) the true city, write GeoJSON and a top-view picture."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ecaaf.config import load_scenario
from ecaaf.io import check_output_file


def city(
    out: Annotated[Path, typer.Option("--out", "-o", help="GeoJSON file to write.")],
    seed: Annotated[int | None, typer.Option(help="Root seed (default: the config's).")] = None,
    config: Annotated[Path | None, typer.Option("--config", "-c", help="Scenario TOML.")] = None,
    png: Annotated[Path | None, typer.Option(help="Also write a top-view PNG.")] = None,
) -> None:
    """Build the city from config + seed and write it as GeoJSON (and optionally a PNG)."""
    from ecaaf.config.resources import RASTER_BYTES_PER_CELL, check_memory
    from ecaaf.world import build_city
    from ecaaf.world.geojson import write_city_geojson

    for target in (out, png):
        if target is not None:
            check_output_file(target, "output path")
    scenario = load_scenario(config, seed=seed)
    a = scenario.area
    check_memory(
        round(a.size_x_m / a.cell_m) * round(a.size_y_m / a.cell_m) * RASTER_BYTES_PER_CELL, "the city"
    )
    c = build_city(scenario)
    if png is not None:
        from ecaaf.plots.city import save_city_png

        save_city_png(c, png, title=f"ecaaf city, seed {scenario.seed}")
    write_city_geojson(c, out)
    sx, sy = c.size_m
    typer.echo(
        f"city: {len(c.boxes)} buildings, {sx:.0f} x {sy:.0f} m, built-up {c.building_fraction:.3f}, "
        f"{len(c.stations)} base stations -> {out}" + (f", {png}" if png else "")
    )
