"""A strategy's belief over a reused map (paper Sec. VI, "Map reuse"): known space is fast.

A mission that starts from a saved map (:mod:`ecaaf.mapping.mapfile`) needs no map updates
where that map already proves the space free, so the speed limit there is the UAV's maximum
(:func:`ecaaf.offload.model.speed_limit_over_known_mps`) instead of the map-update rate's. The
planner should plan with that: :class:`KnownSpaceBelief` predicts ``uav.max_speed_mps`` at the
points the reused map proves free (the point lies above the proven upper bound of its cell's
roof) and the strategy's own prediction elsewhere; everything else it asks the strategy.

This is the planner's *prediction*; the limit the mission enforces is stricter: the path ahead,
out to braking reach, must lie in proven-free space (:class:`ecaaf.sim.mission.Mission`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ecaaf.planning.belief import FloatArray, PlannerBelief


class KnownSpaceBelief:
    """``base`` (a strategy) with the speed limit ``max_speed_mps`` over the space that
    ``known_upper_m`` (the reused map's proven upper roof bounds, (nx, ny), cells of ``cell_m``)
    proves free."""

    def __init__(self, base: PlannerBelief, known_upper_m: FloatArray, max_speed_mps: float) -> None:
        self.base = base
        self.known_upper_m = np.array(known_upper_m, dtype=np.float64)
        self.known_upper_m.flags.writeable = False
        self.max_speed_mps = float(max_speed_mps)

    def __getattr__(self, name: str) -> Any:  # the strategy's hooks and views, unchanged
        return getattr(self.base, name)

    @property
    def cell_m(self) -> float:
        return self.base.cell_m

    @property
    def obstacle_heights_m(self) -> FloatArray:
        return self.base.obstacle_heights_m

    def known_free(self, xyz_m: FloatArray) -> NDArray[np.bool_]:
        """Whether points (..., 3) lie above the reused map's proven roof bound of their cell
        (points outside the area count in the nearest edge cell)."""
        p = np.asarray(xyz_m, dtype=np.float64)
        nx, ny = self.known_upper_m.shape
        c = self.base.cell_m
        ix = np.clip(np.floor(np.nan_to_num(p[..., 0] / c)), 0, nx - 1).astype(np.intp)
        iy = np.clip(np.floor(np.nan_to_num(p[..., 1] / c)), 0, ny - 1).astype(np.intp)
        known: NDArray[np.bool_] = p[..., 2] > self.known_upper_m[ix, iy]
        return known

    def predicted_speed_limit_mps(self, xyz_m: FloatArray) -> FloatArray:
        speed = np.asarray(self.base.predicted_speed_limit_mps(xyz_m), dtype=np.float64)
        return np.where(self.known_free(xyz_m), self.max_speed_mps, speed)

    def predicted_nlos(self, xyz_m: FloatArray) -> FloatArray:
        return self.base.predicted_nlos(xyz_m)
