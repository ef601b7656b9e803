"""Paper Fig. 3: trajectories over the city, LoS parts blue and NLoS parts red."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.lines import Line2D

from ecaaf.plots.city import draw_city, save_figure

if TYPE_CHECKING:
    from ecaaf.sim.trace import Trace
    from ecaaf.world.city import City

NLOS_CODE = 2
LINESTYLES: dict[str, Any] = {"ecaaf": "-", "baseline": "--", "globemap": ":"}


def save_trajectories_png(
    city: City,
    traces: Mapping[str, Trace],
    serving_bs: int,
    path: Path,
    start_m: np.ndarray,
    destination_m: np.ndarray,
    title: str = "",
) -> None:
    fig, ax = plt.subplots(figsize=(9.5, 7))
    draw_city(ax, city, serving=serving_bs)
    handles = []
    for k, (name, tr) in enumerate(traces.items()):
        xy = np.stack([tr["x_m"], tr["y_m"]], axis=1)
        if len(xy) < 2:
            continue
        segs = np.stack([xy[:-1], xy[1:]], axis=1)
        nlos = tr["true_state"][:-1] == NLOS_CODE
        colors = np.where(nlos[:, None], np.array([[0.85, 0.1, 0.1, 1.0]]), np.array([[0.1, 0.3, 0.9, 1.0]]))
        style: Any = LINESTYLES.get(name, ["-", "--", ":", "-."][k % 4])
        ax.add_collection(
            LineCollection(list(segs), colors=list(colors), linewidths=2.2, linestyles=style, zorder=4)
        )
        handles.append(Line2D([], [], color="k", linestyle=style, label=name))
    ax.plot(*start_m[:2], "o", color="k", ms=8, zorder=6)
    ax.plot(*destination_m[:2], "X", color="k", ms=10, zorder=6)
    handles += [
        Line2D([], [], color=(0.1, 0.3, 0.9), lw=2.2, label="LoS to serving BS"),
        Line2D([], [], color=(0.85, 0.1, 0.1), lw=2.2, label="NLoS"),
        Line2D([], [], marker="o", color="k", ls="", label="start"),
        Line2D([], [], marker="X", color="k", ls="", label="destination"),
        Line2D([], [], marker="*", color="tab:blue", mec="k", ms=12, ls="", label="serving BS"),
    ]
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.25, 1.0), fontsize=8, framealpha=0.9)
    if title:
        ax.set_title(title)
    save_figure(fig, path)
