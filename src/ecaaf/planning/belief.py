"""The planner's belief: the small interface every strategy presents to the one planner.

The planner needs three things from a strategy (paper Sec. IV-C, V-A):

- an obstacle raster ``obstacle_heights_m[ix, iy]`` on the city grid (cell ``cell_m``): the
  *proven lower bound* of each cell's roof height (``ExploredMap.lower_m``; 0 where nothing is
  known, so unknown space is optimistically free and replanned as the map grows);
- ``predicted_speed_limit_mps(xyz)``: the speed the predicted offloading link would allow at
  points ``(..., 3)`` (capacity -> SLAM update rate -> speed, paper Sec. IV-B);
- ``predicted_nlos(xyz)``: the predicted probability (0..1) that the serving link is NLoS.

Safety is defined here once, for the planner, its fallback and the tests alike. With margin
``m`` and ``r = ceil(m / cell_m)`` cells, the *inflated* obstacle raster is the Chebyshev
(square) dilation of the lower bounds by ``r`` cells, raised by ``m``:
``H_inf[i, j] = max_{|i'-i|<=r, |j'-j|<=r} lower[i', j'] + m`` (0 where that max is 0). A point
``(x, y, z)`` collides iff ``z < H_inf[cell(x, y)]``. A square dilation is the exact raster
image of inflating every cell-aligned box by ``r * cell_m`` in the L-infinity sense, the same
geometry as the MPC's box constraints.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from ecaaf.errors import InputError
from ecaaf.planning.raster_kernels import points_hit, square_max_filter

FloatArray = NDArray[np.float64]


@runtime_checkable
class PlannerBelief(Protocol):
    """What a strategy believes about obstacles and the link, as the planner queries it."""

    @property
    def cell_m(self) -> float: ...

    @property
    def obstacle_heights_m(self) -> FloatArray:
        """(nx, ny) proven lower bounds of the roof heights, m (0 = free/unknown)."""
        ...

    def predicted_speed_limit_mps(self, xyz_m: FloatArray) -> FloatArray:
        """Speed limit at points (..., 3), m/s; vectorised, finite and >= 0."""
        ...

    def predicted_nlos(self, xyz_m: FloatArray) -> FloatArray:
        """Predicted NLoS probability of the serving link at points (..., 3), in [0, 1]."""
        ...


@dataclass(eq=False)
class FunctionBelief:
    """A belief from an obstacle raster and two vectorised functions (tests, hand-built scenes)."""

    cell_m: float
    obstacle_heights_m: FloatArray
    speed_fn: Callable[[FloatArray], FloatArray]
    nlos_fn: Callable[[FloatArray], FloatArray]

    def predicted_speed_limit_mps(self, xyz_m: FloatArray) -> FloatArray:
        return np.asarray(self.speed_fn(np.asarray(xyz_m, dtype=float)), dtype=float)

    def predicted_nlos(self, xyz_m: FloatArray) -> FloatArray:
        return np.asarray(self.nlos_fn(np.asarray(xyz_m, dtype=float)), dtype=float)


def margin_cells(margin_m: float, cell_m: float) -> int:
    """Dilation radius in cells, r = ceil(margin / cell) (tolerant to float noise)."""
    return max(0, math.ceil(margin_m / cell_m - 1e-9))


def inflated_heights_m(lower_m: FloatArray, cell_m: float, margin_m: float) -> FloatArray:
    """``H_inf``: square dilation by ``ceil(m / c)`` cells, raised by ``m`` where a roof exists."""
    r = margin_cells(margin_m, cell_m)
    a = np.ascontiguousarray(lower_m, dtype=np.float64)
    if a.ndim == 2 and a.size and np.isfinite(a).all():
        grown = square_max_filter(a, r)  # the same values, ~10x faster than scipy's filter
    else:
        grown = ndimage.maximum_filter(a, size=2 * r + 1, mode="constant")
    return np.where(grown > 0, grown + margin_m, 0.0)


def reinflated_heights_m(
    inflated_m: FloatArray,
    before_m: FloatArray,
    lower_m: FloatArray,
    cell_m: float,
    margin_m: float,
    changed: tuple[int, int, int, int] | None = None,
) -> FloatArray:
    """:func:`inflated_heights_m` of ``lower_m``, given ``inflated_m`` of ``before_m`` (same
    shape): only the bounding box of the changed cells, grown by the dilation radius, is
    recomputed (:func:`refreshed_locally`). The map grows by one camera frame per step;
    re-dilating the whole city raster cost ~4 ms a step.
    """
    r = margin_cells(margin_m, cell_m)
    return refreshed_locally(
        inflated_m, before_m, lower_m, r, lambda part: inflated_heights_m(part, cell_m, margin_m), changed
    )


def changed_box(before_m: FloatArray, lower_m: FloatArray) -> tuple[int, int, int, int] | None:
    """Bounding box ``(i0, i1, j0, j1)`` (exclusive ends) of the cells that differ; None if none."""
    changed = np.asarray(lower_m) != before_m
    rows, cols = np.flatnonzero(changed.any(axis=1)), np.flatnonzero(changed.any(axis=0))
    if rows.size == 0:
        return None
    return int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1


def refreshed_locally(
    out_m: FloatArray,
    before_m: FloatArray,
    lower_m: FloatArray,
    reach: int,
    op: Callable[[FloatArray], FloatArray],
    changed: tuple[int, int, int, int] | None = None,
) -> FloatArray:
    """``op(lower_m)``, given ``out_m = op(before_m)``, for an ``op`` whose value at a cell depends
    on the input within ``reach`` cells (chessboard) and that treats cells beyond its input as 0.

    Only the bounding box of the changed cells grown by ``reach`` can change; it is recomputed
    from the input grown by twice ``reach``: the zero padding ``op`` puts beyond that sub-raster
    is exact at the raster's own edge and reaches no recomputed cell elsewhere (they lie
    ``reach`` cells inside it). ``changed``: :func:`changed_box` of the two rasters, when the
    caller has it (several rasters refreshed for one change).
    """
    lower = np.asarray(lower_m, dtype=np.float64)
    box = changed_box(before_m, lower) if changed is None else changed
    out = np.array(out_m, dtype=np.float64)
    if box is None:
        return out
    r = reach
    nx, ny = lower.shape
    i0, i1 = max(box[0] - r, 0), min(box[1] + r, nx)
    j0, j1 = max(box[2] - r, 0), min(box[3] + r, ny)
    a0, a1, b0, b1 = max(i0 - r, 0), min(i1 + r, nx), max(j0 - r, 0), min(j1 + r, ny)
    part = op(lower[a0:a1, b0:b1])
    out[i0:i1, j0:j1] = part[i0 - a0 : i1 - a0, j0 - b0 : j1 - b0]
    return out


def sample_parabolas(
    position_m: FloatArray, velocity_mps: FloatArray, accel_mps2: FloatArray, dt_s: float, step_m: float
) -> FloatArray:
    """Points along the exact double-integrator path, at most ``step_m`` apart, (k, 3).

    Stage ``k`` starts at ``(p_k, v_k)`` with constant acceleration ``a_k``:
    ``p(t) = p_k + v_k t + a_k t^2 / 2`` for ``0 <= t <= dt``.
    """
    p = np.asarray(position_m, dtype=float)
    v = np.asarray(velocity_mps, dtype=float)
    a = np.asarray(accel_mps2, dtype=float)
    n = a.shape[0]
    if n == 0:
        return p[:1].copy()
    speed_bound = np.linalg.norm(v[:n], axis=1) + np.linalg.norm(a, axis=1) * dt_s
    subdiv = int(max(1, math.ceil(float(speed_bound.max()) * dt_s / step_m)))
    tau = np.linspace(0.0, dt_s, subdiv + 1)[:-1]
    pts = p[:n, None, :] + v[:n, None, :] * tau[None, :, None] + 0.5 * a[:, None, :] * tau[None, :, None] ** 2
    return np.concatenate([pts.reshape(-1, 3), p[n : n + 1]], axis=0)


def collision_mask(points_m: FloatArray, inflated_m: FloatArray, cell_m: float) -> NDArray[np.bool_]:
    """True where points (k, 3) are inside the inflated obstacles or outside the raster."""
    pts = np.ascontiguousarray(np.asarray(points_m, dtype=np.float64).reshape(-1, 3))
    return np.asarray(points_hit(pts, np.asarray(inflated_m, dtype=np.float64), float(cell_m)))


def segments_clear(
    a_m: FloatArray, b_m: FloatArray, inflated_m: FloatArray, cell_m: float
) -> NDArray[np.bool_]:
    """Whether each straight segment ``a -> b`` ((n, 3) each) stays out of the inflated
    obstacles and inside the raster, sampled at most ``cell_m / 2`` apart."""
    a = np.asarray(a_m, dtype=float).reshape(-1, 3)
    b = np.asarray(b_m, dtype=float).reshape(-1, 3)
    length = float(np.linalg.norm(b - a, axis=1).max()) if a.shape[0] else 0.0
    k = max(1, math.ceil(length / (0.5 * cell_m)))
    t = np.linspace(0.0, 1.0, k + 1)
    pts = a[:, None, :] + (b - a)[:, None, :] * t[None, :, None]
    hit = collision_mask(pts.reshape(-1, 3), inflated_m, cell_m).reshape(a.shape[0], k + 1)
    return np.asarray(~hit.any(axis=1))


def check_point_free(name: str, xyz_m: FloatArray, inflated_m: FloatArray, cell_m: float) -> None:
    """Raise :class:`InputError` when a point is outside the area or inside an inflated building."""
    p = np.asarray(xyz_m, dtype=float).reshape(3)
    if not np.all(np.isfinite(p)):
        raise InputError(f"{name} contains NaN or infinity")
    sx, sy = inflated_m.shape[0] * cell_m, inflated_m.shape[1] * cell_m
    if not (0 <= p[0] <= sx and 0 <= p[1] <= sy):
        raise InputError(f"{name} = ({p[0]:.1f}, {p[1]:.1f}) lies outside the area [0, {sx}] x [0, {sy}] m")
    if collision_mask(p[None], inflated_m, cell_m)[0]:
        ix, iy = (
            min(int(p[0] // cell_m), inflated_m.shape[0] - 1),
            min(int(p[1] // cell_m), inflated_m.shape[1] - 1),
        )
        raise InputError(
            f"{name} = ({p[0]:.1f}, {p[1]:.1f}, {p[2]:.1f}) lies inside a building inflated by the safety margin"
            f" (obstacle top {inflated_m[ix, iy]:.1f} m)"
        )


def escape_margin(
    lower_m: FloatArray, cell_m: float, margin_m: float, p_m: FloatArray
) -> tuple[float, FloatArray]:
    """Largest margin (whole cells, down to 0) whose inflated raster ``p_m`` lies outside of."""
    lower = np.asarray(lower_m, dtype=float)
    for cells in range(margin_cells(margin_m, cell_m) - 1, -1, -1):
        infl = inflated_heights_m(lower, cell_m, cells * cell_m)
        if not collision_mask(np.asarray(p_m, dtype=float).reshape(1, 3), infl, cell_m)[0]:
            return cells * cell_m, infl
    return 0.0, inflated_heights_m(lower, cell_m, 0.0)
