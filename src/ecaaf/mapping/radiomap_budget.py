"""The radio map's link-budget tables: per cell, the path loss of its state and the BS antenna gain.

Channel gain is ``g = -PL(state) + G_BS + G_UAV`` (:mod:`ecaaf.comm.link`); the radio map's
planning tables hold ``g`` and the capacity it allows. Its terms are tables too (issue 3.3):
``path_loss_los_db`` / ``path_loss_nlos_db`` (TR 36.777 UMa-AV, or the link model's own) and
``bs_gain_db`` (best sector, dBi), per BS on the map's grid, float32. They depend on geometry
only, so they are computed once, on first use (a mission's planner never reads them), and
``path_loss_db`` selects by the current ``state`` as ``gain_db`` does. Queries at arbitrary
points interpolate the state's table trilinearly, exactly as gain and capacity are.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ecaaf.errors import InputError
from ecaaf.geometry.los import NLOS
from ecaaf.mapping.linkmodel import LinkModel
from ecaaf.mapping.radiomap_query import interpolate_selected


@dataclass(frozen=True)
class LinkBudgetTables:
    """(n_bs, nx, ny, nz) float32 each; NaN for BSs without tables (not active)."""

    path_loss_los_db: NDArray[np.float32]
    path_loss_nlos_db: NDArray[np.float32]
    bs_gain_db: NDArray[np.float32]


@dataclass(frozen=True)
class LinkBudgetQuery:
    state: NDArray[np.int8]
    path_loss_db: NDArray[np.float64]
    bs_gain_db: NDArray[np.float64]


class LinkBudgetViews:
    """The link-budget part of :class:`~ecaaf.mapping.radiomap.RadioMap` (a mixin; the
    attributes below are the map's)."""

    link: LinkModel
    bs_xyz_m: NDArray[np.float64]
    x_m: NDArray[np.float64]
    y_m: NDArray[np.float64]
    z_m: NDArray[np.float64]
    active: tuple[int, ...]
    state: NDArray[np.int8]
    _budget: LinkBudgetTables | None = None

    def exact_state(self, b: int, xyz: NDArray[np.float64]) -> NDArray[np.int8]:
        raise NotImplementedError  # RadioMap's

    def link_budget_tables(self) -> LinkBudgetTables:
        """Path loss (LoS and NLoS) and best-sector BS gain on the grid, computed on first use."""
        if self._budget is None:
            pl_fn = getattr(self.link, "path_loss_db", None)
            g_fn = getattr(self.link, "bs_antenna_gain_db", None)
            if pl_fn is None or g_fn is None:
                raise InputError(
                    f"link model {type(self.link).__name__} gives no path_loss_db / bs_antenna_gain_db"
                )
            shape = (self.bs_xyz_m.shape[0], self.x_m.size, self.y_m.size, self.z_m.size)
            pl_los, pl_nlos, g_bs = (np.full(shape, np.nan, np.float32) for _ in range(3))
            pts = np.stack(np.meshgrid(self.x_m, self.y_m, self.z_m, indexing="ij"), axis=-1)
            for b in self.active:
                bs = self.bs_xyz_m[b]
                pl_los[b] = pl_fn(bs, pts, np.ones(shape[1:], dtype=bool))
                pl_nlos[b] = pl_fn(bs, pts, np.zeros(shape[1:], dtype=bool))
                g_bs[b] = g_fn(bs, pts)
            self._budget = LinkBudgetTables(pl_los, pl_nlos, g_bs)
        return self._budget

    @property
    def path_loss_db(self) -> NDArray[np.float32]:
        """(n_bs, nx, ny, nz) path loss of each grid point's current ``state`` (NLoS table where
        NLOS, else LoS: the selection of ``gain_db``), dB."""
        t = self.link_budget_tables()
        return np.where(self.state == NLOS, t.path_loss_nlos_db, t.path_loss_los_db)

    @property
    def bs_gain_db(self) -> NDArray[np.float32]:
        """(n_bs, nx, ny, nz) best-sector BS antenna gain toward each grid point, dBi."""
        return self.link_budget_tables().bs_gain_db

    def link_budget(self, b: int, xyz: NDArray[np.float64]) -> LinkBudgetQuery:
        """State (exact, as :meth:`RadioMap.query`), path loss and BS gain (trilinear in the
        state's table) at points (..., 3)."""
        t = self.link_budget_tables()
        state = self.exact_state(b, xyz)
        p = np.ascontiguousarray(np.asarray(xyz, dtype=np.float64).reshape(-1, 3))
        pl = np.empty(p.shape[0])
        g = np.empty(p.shape[0])
        interpolate_selected(
            self.x_m, self.y_m, self.z_m, t.path_loss_los_db[b], t.path_loss_nlos_db[b],
            t.bs_gain_db[b], t.bs_gain_db[b], p, state.reshape(-1), pl, g,
        )  # fmt: skip
        shape = state.shape
        return LinkBudgetQuery(state, pl.reshape(shape), g.reshape(shape))


__all__ = ["LinkBudgetQuery", "LinkBudgetTables", "LinkBudgetViews"]
