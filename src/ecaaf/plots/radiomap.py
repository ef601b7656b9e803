"""Paper Fig. 5 style: the explored 3D map (top view) beside a horizontal slice of the radio map."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import ListedColormap

from ecaaf.mapping.explored import ExploredMap
from ecaaf.mapping.radiomap import RadioMap
from ecaaf.plots.city import save_figure


def radiomap_slice_figure(explored: ExploredMap, rm: RadioMap, b: int, z_m: float) -> Any:
    """Left: known heights (unknown cells hatched grey). Right: gain at altitude z, NLoS hatched."""
    X, Y = np.meshgrid(rm.x_m, rm.y_m, indexing="ij")
    q = rm.query(b, np.stack([X, Y, np.full(X.shape, z_m)], axis=-1))
    sx, sy = explored.shape[0] * explored.cell_m, explored.shape[1] * explored.cell_m
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(12.5, 5.6))
    known = explored.heights_m
    im0 = ax0.imshow(np.ma.masked_invalid(known).T, origin="lower", extent=(0, sx, 0, sy), cmap="Greys",
                     vmin=-0.25 * max(1.0, float(np.nanmax(known, initial=1.0))))  # fmt: skip
    unknown = np.where(explored.known, np.nan, 1.0)
    ax0.imshow(unknown.T, origin="lower", extent=(0, sx, 0, sy), cmap=ListedColormap(["#f4c27a"]), alpha=0.6)
    fig.colorbar(im0, ax=ax0, label="known roof height (m); orange = unexplored", shrink=0.8)
    ax0.set_title(f"explored 3D map ({100 * explored.coverage():.0f} % known)")
    im1 = ax1.pcolormesh(rm.x_m, rm.y_m, q.gain_db.T, shading="nearest", cmap="viridis")
    fig.colorbar(im1, ax=ax1, label="channel gain (dB)", shrink=0.8)
    ax1.contourf(
        rm.x_m, rm.y_m, (q.state == 2).T.astype(float), levels=[0.5, 1.5], colors="none", hatches=["///"]
    )
    ax1.contour(rm.x_m, rm.y_m, (q.state == 1).T.astype(float), levels=[0.5], colors="w", linewidths=0.6)
    ax1.set_title(f"radio map of BS{b} at z = {z_m:g} m (hatched: NLoS, white: assumed-LoS edge)")
    for ax in (ax0, ax1):
        for k, (x, y, _z) in enumerate(rm.bs_xyz_m):
            ax.plot(x, y, "*", ms=15 if k == b else 11, color="tab:blue" if k == b else "tab:orange", mec="k")
        ax.set_xlim(0, sx)
        ax.set_ylim(0, sy)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    return fig


def save_radiomap_png(explored: ExploredMap, rm: RadioMap, b: int, z_m: float, path: Path) -> None:
    save_figure(radiomap_slice_figure(explored, rm, b, z_m), path)


def belief_vs_truth_figure(
    explored: ExploredMap, belief: RadioMap, truth: RadioMap, b: int, z_m: float, trajectory_xy_m: Any = None
) -> Any:
    """Paper Fig. 5 after a mission: the explored map, the UAV's radio map and the true one.

    Middle and right panels: uplink capacity of BS ``b`` at altitude ``z_m`` (same colour
    scale), NLoS hatched; the flown trajectory, when given, drawn over all three.
    """
    X, Y = np.meshgrid(belief.x_m, belief.y_m, indexing="ij")
    pts = np.stack([X, Y, np.full(X.shape, z_m)], axis=-1)
    qb, qt = belief.query_table(b, pts), truth.query_table(b, pts)
    sx, sy = explored.shape[0] * explored.cell_m, explored.shape[1] * explored.cell_m
    fig, axes = plt.subplots(1, 3, figsize=(18, 5.6))
    known = explored.heights_m
    axes[0].imshow(np.ma.masked_invalid(known).T, origin="lower", extent=(0, sx, 0, sy), cmap="Greys",
                   vmin=-0.25 * max(1.0, float(np.nanmax(known, initial=1.0))))  # fmt: skip
    unknown = np.where(explored.known, np.nan, 1.0)
    axes[0].imshow(
        unknown.T, origin="lower", extent=(0, sx, 0, sy), cmap=ListedColormap(["#f4c27a"]), alpha=0.6
    )
    axes[0].set_title(f"explored map ({100 * explored.coverage():.0f} % known; orange = unexplored)")
    vmax = float(max(qb.capacity_bps.max(), qt.capacity_bps.max())) / 1e6
    for ax, q, title in ((axes[1], qb, "UAV's radio map"), (axes[2], qt, "true radio map")):
        im = ax.pcolormesh(belief.x_m, belief.y_m, q.capacity_bps.T / 1e6, shading="nearest", cmap="viridis",
                           vmin=0, vmax=vmax)  # fmt: skip
        ax.contourf(belief.x_m, belief.y_m, (q.state == 2).T.astype(float), levels=[0.5, 1.5], colors="none",
                    hatches=["///"])  # fmt: skip
        ax.set_title(f"{title}: uplink to BS{b} at z = {z_m:g} m (hatched NLoS)")
        fig.colorbar(im, ax=ax, label="uplink capacity (Mbit/s)", shrink=0.8)
    for ax in axes:
        if trajectory_xy_m is not None:
            ax.plot(trajectory_xy_m[:, 0], trajectory_xy_m[:, 1], "-", color="tab:red", lw=1.5)
        for k, (x, y, _z) in enumerate(belief.bs_xyz_m):
            ax.plot(x, y, "*", ms=15 if k == b else 11, color="tab:blue" if k == b else "tab:orange", mec="k")
        ax.set_xlim(0, sx)
        ax.set_ylim(0, sy)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    return fig
