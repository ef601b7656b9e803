"""The time-to-go field's obstacle inputs: blocked layers (cached) and the goal's line-of-sight sources.

Split from :mod:`ecaaf.planning.timetogo` (which re-exports the public names).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ecaaf.errors import InputError
from ecaaf.planning.belief import FloatArray, PlannerBelief, inflated_heights_m
from ecaaf.planning.fieldgrid import FieldGrid
from ecaaf.planning.raster_kernels import block_max

__all__ = ["blocked_layers", "cached_blocked_layers", "nearest_cell", "seen_from_goal"]


def blocked_layers(
    lower_m: FloatArray,
    cell_m: float,
    margin_m: float,
    grid: FieldGrid,
    inflated_m: FloatArray | None = None,
    vertical_extra_m: float = 0.0,
) -> NDArray[np.bool_]:
    """(nx, ny, nz) coarse cells blocked in each layer: any fine cell inflated above the layer.

    ``inflated_m``: the inflated raster when the caller already has it (same margin).
    ``vertical_extra_m``: extra clearance over roofs (the MPC's margin exceeds the safety margin
    by the distance flown between checked samples; a roof the field overflies with less is a
    wall to the MPC, which then parked in front of it: seed 0, baseline, at 50 m).
    """
    ratio = grid.xy_step_m / cell_m
    if abs(ratio - round(ratio)) > 1e-9:
        raise InputError(
            f"time-to-go xy_step_m ({grid.xy_step_m}) must be a whole number of raster cells ({cell_m} m)"
        )
    q = round(ratio)
    h = inflated_heights_m(lower_m, cell_m, margin_m) if inflated_m is None else inflated_m
    nx, ny = grid.x_m.size, grid.y_m.size
    # The highest inflated fine cell of each coarse cell (cells beyond the raster count 0 m).
    top = block_max(np.ascontiguousarray(h, dtype=np.float64), nx, ny, q)
    return top[:, :, None] + np.where(top > 0, vertical_extra_m, 0.0)[:, :, None] > grid.z_m[None, None, :]


def cached_blocked_layers(
    cache: dict[str, Any],
    belief: PlannerBelief,
    margin_m: float,
    grid: FieldGrid,
    inflated_m: FloatArray | None = None,
    vertical_extra_m: float = 0.0,
) -> NDArray[np.bool_]:
    """:func:`blocked_layers` of the belief's raster, kept in ``cache`` while the raster is unchanged.

    ``inflated_m`` must be the raster inflated by ``margin_m`` (or None): it is not in the key.
    """
    # The raster's bytes are the key (a memcmp: hashing them cost ~2 ms per replanning step).
    raster = np.ascontiguousarray(belief.obstacle_heights_m, dtype=np.float64)
    key = (raster.tobytes(), raster.shape, float(margin_m), float(vertical_extra_m))
    if cache.get("blocked_key") != key:
        cache["blocked_key"] = key
        cache["blocked_version"] = int(cache.get("blocked_version", 0)) + 1
        cache["blocked"] = blocked_layers(
            belief.obstacle_heights_m, belief.cell_m, margin_m, grid, inflated_m, vertical_extra_m
        )
        cache.pop("edt_key", None)
    blocked: NDArray[np.bool_] = cache["blocked"]
    return blocked


def seen_from_goal(
    grid: FieldGrid, goal_m: FloatArray, blocked: NDArray[np.bool_], dist_m: FloatArray, radius_m: float
) -> NDArray[np.bool_]:
    """Free cells within ``radius_m`` of the goal whose straight segment to it crosses no blocked
    cell (sampled every quarter cell, nearest cell)."""
    cand = np.argwhere((dist_m <= radius_m) & ~blocked)
    out = np.zeros(blocked.shape, dtype=bool)
    if cand.size == 0:
        return out
    centres = np.stack([grid.x_m[cand[:, 0]], grid.y_m[cand[:, 1]], grid.z_m[cand[:, 2]]], axis=1)
    n = max(2, math.ceil(4 * radius_m / min(grid.xy_step_m, grid.z_step_m)) + 1)
    u = np.linspace(0.0, 1.0, n)[None, :, None]
    samples = centres[:, None, :] + u * (goal_m - centres)[:, None, :]
    i, j, l = nearest_cell(grid, samples)
    clear = ~blocked[i, j, l].any(axis=1)
    out[tuple(cand[clear].T)] = True
    return out


def nearest_cell(
    grid: FieldGrid, xyz_m: FloatArray
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]]:
    """Nearest cell (i, j, l) of points (..., 3), clamped into the grid."""
    p = grid.clamp(np.asarray(xyz_m, dtype=float))
    out = []
    for k, ax in enumerate((grid.x_m, grid.y_m, grid.z_m)):
        step = ax[1] - ax[0]
        out.append(np.clip(np.rint((p[..., k] - ax[0]) / step).astype(np.intp), 0, ax.size - 1))
    return out[0], out[1], out[2]
