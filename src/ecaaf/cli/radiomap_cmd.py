"""``ecaaf radiomap``: build the radio map of a city (or of an explored map) and write it.

    ecaaf radiomap (--city city.geojson | --seed S) [--config F] [--explored FILE]
                   --out map.npz [--png slice.png --z 40 --bs 0] [--link-model comm|free-space]

Without ``--explored`` the map is built from the true city (GlobeMap's full knowledge).

Output ``.npz`` (numpy, no pickles; n_bs stations, grid nx x ny x nz), written by
:meth:`ecaaf.mapping.radiomap.RadioMap.save` (``RadioMap.load`` reads it back as a working map):

=================  ======================  =======  ===========================================
array              shape                   dtype    meaning
=================  ======================  =======  ===========================================
x_m, y_m, z_m      (nx,), (ny,), (nz,)     float64  grid axes in the area frame, m
bs_xyz_m           (n_bs, 3)               float64  BS antenna positions, m (BS-centred axes of
                                                    BS b: x_m - bs_xyz_m[b, 0], ...)
state              (n_bs, nx, ny, nz)      int8     0 LOS, 1 ASSUMED_LOS, 2 NLOS
gain_db            (n_bs, nx, ny, nz)      float32  channel gain -PL + G_bs + G_uav, dB
capacity_bps       (n_bs, nx, ny, nz)      float32  uplink capacity, bit/s
path_loss_db       (n_bs, nx, ny, nz)      float32  path loss of the point's state (NLoS model
                                                    where NLOS, else LoS), dB
bs_gain_db         (n_bs, nx, ny, nz)      float32  best-sector BS antenna gain toward it, dBi
z_lower_m          (n_bs, nx, ny)          float64  min clear altitude vs proven heights (below:
                                                    NLoS); +inf above the top, -inf below
z_upper_m          (n_bs, nx, ny)          float64  min clear altitude vs possible heights (at or
                                                    above: LoS); +inf above the top, -inf below
state_names        (3,)                    str      names of the state codes
link_model         ()                      str      "comm" or "free-space" (stand-in)
=================  ======================  =======  ===========================================

The file also holds what ``RadioMap.load`` needs to restore the map (the explored bounds, both
states' tables, the CSI bins marked NLoS, ...: ``ecaaf.mapping.radiomap.map.SAVED_STATE``).
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from ecaaf.errors import InputError


def radiomap(
    out: Annotated[Path, typer.Option("--out", "-o", help="Radio map .npz to write.")],
    city_file: Annotated[Path | None, typer.Option("--city", help="City GeoJSON (else --seed).")] = None,
    seed: Annotated[int | None, typer.Option(help="Generate the city from this seed.")] = None,
    config: Annotated[Path | None, typer.Option("--config", "-c", help="Scenario TOML.")] = None,
    explored: Annotated[Path | None, typer.Option(help="Explored-map .npz (default: the true city).")] = None,
    png: Annotated[Path | None, typer.Option(help="Also write a Fig. 5 style slice PNG.")] = None,
    z: Annotated[float, typer.Option("--z", help="Altitude of the PNG slice, m.")] = 40.0,
    bs: Annotated[int, typer.Option("--bs", help="Base station shown in the PNG.")] = 0,
    link_model: Annotated[
        str, typer.Option(help="'comm' (ecaaf.comm channel) or 'free-space' (geometry-test stand-in).")
    ] = "comm",
) -> None:
    """Build per-BS link state, channel gain and uplink capacity on the scenario's 3D grid."""
    from ecaaf.config import load_scenario
    from ecaaf.config.resources import check_memory, estimate_mission_memory
    from ecaaf.io import atomic_write_bytes, check_output_file
    from ecaaf.mapping.explored import ExploredMap
    from ecaaf.mapping.radiomap import FreeSpaceLinkModel, LinkModel, RadioMap, comm_link_model
    from ecaaf.world import build_city
    from ecaaf.world.geojson import read_city_geojson

    if (city_file is None) == (seed is None):
        raise InputError("give exactly one of --city FILE or --seed S")
    for target in (out, png):
        if target is not None:
            check_output_file(target, "output path")
    if link_model not in ("comm", "free-space"):
        raise InputError(f"--link-model must be 'comm' or 'free-space', got {link_model!r}")
    if not np.isfinite(z):
        raise InputError("--z must be a finite altitude")
    scenario = load_scenario(config, seed=seed)
    est = estimate_mission_memory(scenario)
    check_memory(est.parts["height rasters"] + est.parts["radio map"], "the radio map")
    city = read_city_geojson(city_file, scenario) if city_file is not None else build_city(scenario)
    belief = (
        ExploredMap.load(explored, city.shape, city.cell_m)
        if explored is not None
        else ExploredMap.from_truth(city.heights_m, city.cell_m)
    )
    link: LinkModel = (
        comm_link_model(scenario) if link_model == "comm" else FreeSpaceLinkModel.from_scenario(scenario)
    )
    rm = RadioMap.build(belief, city.stations, scenario, link=link)
    png_bytes = None
    if png is not None:
        if not 0 <= bs < rm.n_bs:
            raise InputError(f"--bs {bs} out of range 0..{rm.n_bs - 1}")
        if not rm.z_m[0] <= z <= rm.z_m[-1]:
            raise InputError(f"--z {z} outside the radio map's altitudes [{rm.z_m[0]}, {rm.z_m[-1]}] m")
        import matplotlib.pyplot as plt

        from ecaaf.plots.radiomap import radiomap_slice_figure

        fig = radiomap_slice_figure(belief, rm, bs, z)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
        plt.close(fig)
        png_bytes = buf.getvalue()
    rm.save(out)
    if png is not None and png_bytes is not None:
        atomic_write_bytes(png, png_bytes)
    counts = np.bincount(rm.state.ravel(), minlength=3) / rm.state.size
    typer.echo(
        f"radio map: {rm.n_bs} BSs x {rm.x_m.size} x {rm.y_m.size} x {rm.z_m.size} points, "
        f"LoS {counts[0]:.3f} / assumed {counts[1]:.3f} / NLoS {counts[2]:.3f} -> {out}"
        + (f", {png}" if png else "")
    )
