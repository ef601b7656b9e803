"""The time-to-go field's obstacle inputs: blocked layers (cached) and the goal's line-of-sight sources.

A coarse field cell is blocked in a layer when the highest inflated fine cell under it
(:func:`block_max`, compiled) reaches above the layer's altitude, and solid there when the
lowest one does (:func:`block_min`): a blocked cell that is not solid is one the safety gate
lets the UAV fly in (part of it is free at that altitude, or only the field's extra clearance
over a roof closes it), which the fill treats differently (:mod:`ecaaf.planning.field.fill`).
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from ecaaf.errors import InputError
from ecaaf.planning.belief import PlannerBelief
from ecaaf.planning.field.grid import FieldGrid, nearest_cell
from ecaaf.planning.raster import FloatArray, inflated_heights_m

__all__ = [
    "block_max",
    "block_min",
    "blocked_layers",
    "cached_blocked_layers",
    "cached_solid_layers",
    "seen_from_goal",
    "solid_layers",
]


@numba.njit(cache=True)
def _block_extreme(h: NDArray[np.float64], nx: int, ny: int, q: int, maximum: bool) -> NDArray[np.float64]:
    """(nx, ny) maxima (or minima) of the q x q blocks of ``h``, cells beyond ``h`` counting 0,
    NaN propagating: what :func:`block_max` and :func:`block_min` answer."""
    out = np.empty((nx, ny))
    rows, cols = h.shape
    for bi in range(nx):
        for bj in range(ny):
            m = -np.inf if maximum else np.inf
            for i in range(bi * q, bi * q + q):
                for j in range(bj * q, bj * q + q):
                    v = h[i, j] if i < rows and j < cols else 0.0
                    if (v > m if maximum else v < m) or v != v:
                        m = v
                        if v != v:
                            break
                if m != m:
                    break
            out[bi, bj] = m
    return out


@numba.njit(cache=True)
def block_max(h: NDArray[np.float64], nx: int, ny: int, q: int) -> NDArray[np.float64]:
    """(nx, ny) maxima of the q x q blocks of ``h``, cells beyond ``h`` counting 0 (NaN propagates).

    ``pad.reshape(nx, q, ny, q).max(axis=(1, 3))`` of the zero-padded raster, without the
    strided reduction (4 ms per replanning step).
    """
    return _block_extreme(h, nx, ny, q, True)


@numba.njit(cache=True)
def block_min(h: NDArray[np.float64], nx: int, ny: int, q: int) -> NDArray[np.float64]:
    """(nx, ny) minima of the q x q blocks of ``h``, cells beyond ``h`` counting 0 (NaN propagates):
    ``pad.reshape(nx, q, ny, q).min(axis=(1, 3))`` of the zero-padded raster (as :func:`block_max`)."""
    return _block_extreme(h, nx, ny, q, False)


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
    wall to the MPC, which then parked in front of it).
    """
    q = _fine_cells_per_step(grid, cell_m)
    h = inflated_heights_m(lower_m, cell_m, margin_m) if inflated_m is None else inflated_m
    nx, ny = grid.x_m.size, grid.y_m.size
    # The highest inflated fine cell of each coarse cell (cells beyond the raster count 0 m).
    top = block_max(np.ascontiguousarray(h, dtype=np.float64), nx, ny, q)
    return top[:, :, None] + np.where(top > 0, vertical_extra_m, 0.0)[:, :, None] > grid.z_m[None, None, :]


def solid_layers(
    lower_m: FloatArray, cell_m: float, margin_m: float, grid: FieldGrid, inflated_m: FloatArray | None = None
) -> NDArray[np.bool_]:
    """(nx, ny, nz) coarse cells solid in each layer: every fine cell inflated above the layer's
    altitude, so that the safety gate lets the UAV into none of it there (arguments as
    :func:`blocked_layers`; the field's extra clearance over roofs does not count)."""
    q = _fine_cells_per_step(grid, cell_m)
    h = inflated_heights_m(lower_m, cell_m, margin_m) if inflated_m is None else inflated_m
    low = block_min(np.ascontiguousarray(h, dtype=np.float64), grid.x_m.size, grid.y_m.size, q)
    solid: NDArray[np.bool_] = low[:, :, None] > grid.z_m[None, None, :]
    return solid


def _fine_cells_per_step(grid: FieldGrid, cell_m: float) -> int:
    """Raster cells per field step along x and y (a whole number, else InputError)."""
    ratio = grid.xy_step_m / cell_m
    if abs(ratio - round(ratio)) > 1e-9:
        raise InputError(
            f"time-to-go xy_step_m ({grid.xy_step_m}) must be a whole number of raster cells ({cell_m} m)"
        )
    return round(ratio)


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


def cached_solid_layers(
    cache: dict[str, Any],
    belief: PlannerBelief,
    margin_m: float,
    grid: FieldGrid,
    inflated_m: FloatArray | None = None,
) -> NDArray[np.bool_]:
    """:func:`solid_layers` of the raster :func:`cached_blocked_layers` last saw with this
    ``cache`` (call that first), kept while it is unchanged."""
    if cache.get("solid_key") != cache["blocked_key"]:
        cache["solid_key"] = cache["blocked_key"]
        cache["solid"] = solid_layers(belief.obstacle_heights_m, belief.cell_m, margin_m, grid, inflated_m)
    solid: NDArray[np.bool_] = cache["solid"]
    return solid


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
