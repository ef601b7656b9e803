"""The probabilistic radio map: P(LoS), expected capacity and expected speed on the radio-map grid.

**What it answers.** For the segment from base station b to each node of the radio map's grid
(:func:`~ecaaf.mapping.radiomap.grid_axis` axes of the scenario's ``radiomap`` section, shared
with :class:`~ecaaf.mapping.radiomap.RadioMap`), the probability that no building blocks it,
given what the explored map proves (per cell ``lower_m <= h <= upper_m``) and, for what it does
not, the city's stated statistics (:class:`~ecaaf.mapping.plosmap.prior.CityPrior`: clipped
Rayleigh heights, independent per lot of the known street grid, or a Poisson crossing process
where no grid is known). The equations of one ray are in :mod:`ecaaf.mapping.plosmap._kernels`:

    P_LoS = 0                                                     if a crossing surely blocks
    P_LoS = exp(-sum_cells lambda l_c P(H > m_c | l_c, u_c)) * prod_lots P(H_g <= t_g | L_g, U_g)

(the first factor only under the Poisson layout, the product only under the lots layout).
With every cell known it is 1 where :func:`ecaaf.geometry.los.segment_states` says LoS and 0
where it says NLoS; proven LoS stays 1 and proven NLoS 0 on any map.

**What follows from it.** With the link model's LoS and NLoS capacities ``C_L``, ``C_N`` at the
node (the radio map's :class:`~ecaaf.mapping.radiomap.LinkModel`) and the speed limits
``v_L = v(C_L)``, ``v_N = v(C_N)`` of a speed model (the offloading model's capacity -> map-update
rate -> speed limit, passed in as a callable: :func:`ecaaf.offload.model.predicted_speed_limit_mps`):

    E[C]   = P C_L + (1 - P) C_N              expected uplink capacity, bit/s
    E[v]   = P v_L + (1 - P) v_N              expected speed limit, m/s
    E[1/v] = P / v_L + (1 - P) / v_N          expected slowness, s/m (what expected time adds up)

**Incremental.** :meth:`ProbabilisticRadioMap.update` takes the changed cells; a column (all
layers of one grid xy) is marked for a recompute when its BS ray can touch a changed cell or
any cell of a lot whose conditioning interval ``[L_g, U_g]`` changed (the rays reaching a lot
cross its boundary cells: :class:`~ecaaf.mapping.radiomap.dirty.ColumnIndex` wedges of those,
every column when the BS stands in the lot). Marked columns are recomputed when next read (a
query reads the four columns round each point; a whole table flushes them all) by the kernel
of the build, so an updated map equals a rebuild bit for bit.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ecaaf.config import Scenario
from ecaaf.errors import InputError
from ecaaf.geometry.los import NLOS, segment_states
from ecaaf.mapping.explored import ExploredMap
from ecaaf.mapping.plosmap._kernels import (
    JUMP_CELLS,
    LAYOUT_LOTS,
    LAYOUT_POISSON,
    PlosInputs,
    interpolate,
    point_probabilities,
    point_probabilities_serial,
    recompute_columns,
    recompute_columns_serial,
    refresh_blocks,
    take_dirty_corners,
)
from ecaaf.mapping.plosmap.prior import NO_LOT, CityPrior
from ecaaf.mapping.radiomap.dirty import ColumnIndex
from ecaaf.mapping.radiomap.tables import LinkModel, comm_link_model, grid_axis
from ecaaf.world.stations import BaseStation

FloatArray = NDArray[np.float64]
#: Column (or point) counts below this are computed on the calling thread: waking the thread
#: pool costs more than the work (the radio map's threshold, :mod:`ecaaf.mapping.radiomap.map`).
SERIAL_COLUMNS = 2048
#: capacity_bps (...) -> speed limit m/s (...): the offloading model's prediction.
SpeedModel = Callable[[FloatArray], FloatArray]


@dataclass(frozen=True)
class PlosQuery:
    """Trilinear interpolations of one BS's tables at points (...,)."""

    p_los: FloatArray
    capacity_bps: FloatArray  # E[C]
    speed_mps: FloatArray  # E[v]; NaN without a speed model
    slowness_s_per_m: FloatArray  # E[1/v]; NaN without a speed model


def _group_lists(ids: NDArray[np.int64], n: int) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """(order, starts): the flat cells of group g are ``order[starts[g]:starts[g + 1]]``."""
    keep = np.flatnonzero(ids >= 0)
    order = keep[np.argsort(ids[keep], kind="stable")].astype(np.int64)
    starts = np.searchsorted(ids[order], np.arange(n + 1)).astype(np.int64)
    return order, starts


class ProbabilisticRadioMap:
    """Per-BS P(LoS) and expected link tables on the radio map's grid; build with :meth:`build`."""

    def __init__(
        self,
        explored: ExploredMap,
        bs_xyz_m: FloatArray,
        x_m: FloatArray,
        y_m: FloatArray,
        z_m: FloatArray,
        prior: CityPrior,
        link: LinkModel,
        speed_model: SpeedModel | None = None,
        active: Sequence[int] | None = None,
        jump_cells: int = JUMP_CELLS,
    ) -> None:
        if jump_cells < 0:
            raise InputError(f"jump_cells must be >= 0 (got {jump_cells})")
        if prior.lots.shape != explored.shape:
            raise InputError(
                f"city prior is on a {prior.lots.shape} grid, the explored map is {explored.shape}"
            )
        self.cell_m = float(explored.cell_m)
        self.shape_cells = explored.shape
        self.prior = prior
        self._lower = np.ascontiguousarray(explored.lower_m, dtype=np.float64).copy()
        self._upper = np.ascontiguousarray(explored.upper_m, dtype=np.float64).copy()
        self._lots = np.ascontiguousarray(prior.lots, dtype=np.int32)
        self._layout = LAYOUT_LOTS if prior.layout == "lots" else LAYOUT_POISSON
        self._lot_lo, self._lot_hi = prior.lot_bounds(self._lower, self._upper)
        self._bsz = int(jump_cells)
        nbx = -(-explored.shape[0] // self._bsz) if self._bsz else 1
        nby = -(-explored.shape[1] // self._bsz) if self._bsz else 1
        self._blk_lot = np.zeros((nbx, nby), np.int32)
        self._blk_lo_max = np.zeros((nbx, nby))
        self._blk_up_min = np.zeros((nbx, nby))
        self._blk_up_max = np.zeros((nbx, nby))
        if self._bsz:
            bi, bj = np.meshgrid(np.arange(nbx), np.arange(nby), indexing="ij")
            self._refresh_blocks(bi.ravel(), bj.ravel())
        self.bs_xyz_m = np.ascontiguousarray(bs_xyz_m, dtype=np.float64).reshape(-1, 3)
        self.x_m, self.y_m, self.z_m = x_m, y_m, z_m
        self.link = link
        self.speed_model = speed_model
        nb, shape = self.bs_xyz_m.shape[0], (x_m.size, y_m.size, z_m.size)
        self.active = tuple(range(nb)) if active is None else tuple(sorted({int(b) for b in active}))
        if not self.active or self.active[0] < 0 or self.active[-1] >= nb:
            raise InputError(f"active base stations {active!r} must be a non-empty subset of 0..{nb - 1}")
        # The lots' cells, and the cells whose wedges hold every ray reaching a lot: its
        # boundary cells and any cell whose closed square holds a BS (rays start inside).
        ids = self._lots.ravel().astype(np.int64)
        self._lot_cells = _group_lists(ids, prior.n_lots)
        self._lot_touch = _group_lists(self._touch_ids(), prior.n_lots)
        pts = np.stack(np.meshgrid(x_m, y_m, z_m, indexing="ij"), axis=-1)
        f32 = np.float32
        self.capacity_los_bps = np.full((nb, *shape), np.nan, f32)
        self.capacity_nlos_bps = np.full((nb, *shape), np.nan, f32)
        self.speed_los_mps = np.full((nb, *shape), np.nan, f32)
        self.speed_nlos_mps = np.full((nb, *shape), np.nan, f32)
        self._columns: dict[int, ColumnIndex] = {}
        both = getattr(link, "gain_tables_db", None)
        for b in self.active:
            bs = self.bs_xyz_m[b]
            g_los, g_nlos = (
                both(bs, pts)
                if both is not None
                else (
                    link.gain_db(bs, pts, np.full(shape, True)),
                    link.gain_db(bs, pts, np.full(shape, False)),
                )
            )
            self.capacity_los_bps[b] = link.capacity_bps(g_los)
            self.capacity_nlos_bps[b] = link.capacity_bps(g_nlos)
            if speed_model is not None:
                self.speed_los_mps[b] = self._speed(self.capacity_los_bps[b])
                self.speed_nlos_mps[b] = self._speed(self.capacity_nlos_bps[b])
            self._columns[b] = ColumnIndex(bs, x_m, y_m)
        self._p_los = np.full((nb, *shape), np.nan)
        self._exp_capacity = np.full((nb, *shape), np.nan, f32)
        self._exp_speed = np.full((nb, *shape), np.nan, f32)
        self._exp_slowness = np.full((nb, *shape), np.nan, f32)
        self._dirty = {b: np.ones(x_m.size * y_m.size, dtype=np.uint8) for b in self.active}

    def _refresh_blocks(self, bi: NDArray[np.int64], bj: NDArray[np.int64]) -> None:
        refresh_blocks(
            self._lower, self._upper, self._lots, self._bsz, np.ascontiguousarray(bi, dtype=np.int64),
            np.ascontiguousarray(bj, dtype=np.int64), self._blk_lot, self._blk_lo_max, self._blk_up_min,
            self._blk_up_max,
        )  # fmt: skip

    def _inputs(self) -> PlosInputs:
        h = self.prior.height
        return PlosInputs(
            self._lower, self._upper, self.cell_m, self._lots, self._lot_lo, self._lot_hi, self._layout,
            self.prior.crossing_rate_per_m, h.gamma_m, h.min_m, h.max_m, self._bsz, self._blk_lot,
            self._blk_lo_max, self._blk_up_min, self._blk_up_max,
        )  # fmt: skip

    def _speed(self, capacity_bps: NDArray[np.float32]) -> NDArray[np.float32]:
        if self.speed_model is None:
            raise InputError("the probabilistic radio map was built without a speed model")
        v = np.asarray(self.speed_model(np.asarray(capacity_bps, dtype=np.float64)), dtype=np.float64)
        if v.shape != capacity_bps.shape or not np.all(np.isfinite(v)) or np.any(v <= 0):
            raise InputError("speed_model must return one positive finite speed per capacity")
        return v.astype(np.float32)

    def _touch_ids(self) -> NDArray[np.int64]:
        """Per flat cell the lot it is a touch cell of (boundary, or holding a BS), else -1."""
        lots = self._lots
        pad = np.pad(lots, 1, constant_values=NO_LOT)
        inner = pad[1:-1, 1:-1]
        boundary = (
            (pad[:-2, 1:-1] != inner)
            | (pad[2:, 1:-1] != inner)
            | (pad[1:-1, :-2] != inner)
            | (pad[1:-1, 2:] != inner)
        )
        c = self.cell_m
        nx, ny = lots.shape
        for x, y, _z in self.bs_xyz_m:
            for i in {int(np.floor(x / c)), int(np.ceil(x / c)) - 1}:
                for j in {int(np.floor(y / c)), int(np.ceil(y / c)) - 1}:
                    if 0 <= i < nx and 0 <= j < ny:
                        boundary[i, j] = True
        return np.where(boundary & (lots != NO_LOT), lots, NO_LOT).ravel().astype(np.int64)

    # -- construction ---------------------------------------------------------------------------
    @classmethod
    def build(
        cls,
        explored: ExploredMap,
        stations: Sequence[BaseStation],
        scenario: Scenario,
        *,
        prior: CityPrior | None = None,
        link: LinkModel | None = None,
        speed_model: SpeedModel | None = None,
        active: Sequence[int] | None = None,
        jump_cells: int = JUMP_CELLS,
    ) -> ProbabilisticRadioMap:
        """The map of ``explored`` for ``stations`` on the scenario's radio-map grid.

        ``prior`` defaults to :meth:`CityPrior.from_scenario` (with these stations), ``link`` to
        the real channel (:func:`~ecaaf.mapping.radiomap.comm_link_model`); without
        ``speed_model`` the speed tables are NaN. ``jump_cells``: the traversal's block size (0:
        cell by cell; the tables are the same either way, only slower). Raises :class:`InputError` for a map that does
        not match the area, no stations, or a BS inside a building of the explored lower bound.
        """
        if len(stations) == 0:
            raise InputError("probabilistic radio map needs at least one base station")
        area, rc = scenario.area, scenario.radiomap
        want = (round(area.size_x_m / area.cell_m), round(area.size_y_m / area.cell_m))
        if explored.shape != want or abs(explored.cell_m - area.cell_m) > 1e-9:
            raise InputError(
                f"explored map is {explored.shape} cells of {explored.cell_m} m, the area is {want} of {area.cell_m} m"
            )
        bs = np.array([s.position_m for s in stations], dtype=np.float64)
        if not np.all(np.isfinite(bs)):
            raise InputError("base-station position contains NaN or infinity")
        inside = segment_states(explored.lower_m, explored.lower_m, explored.cell_m, bs, bs) == NLOS
        if inside.any():
            k = int(np.argmax(inside))
            raise InputError(f"base station {stations[k].index} at {tuple(bs[k])} is inside a building")
        return cls(
            explored,
            bs,
            grid_axis(0.0, area.size_x_m, rc.xy_step_m),
            grid_axis(0.0, area.size_y_m, rc.xy_step_m),
            grid_axis(rc.z_min_m, rc.z_max_m, rc.z_step_m),
            prior if prior is not None else CityPrior.from_scenario(scenario, stations),
            link if link is not None else comm_link_model(scenario),
            speed_model,
            active,
            jump_cells,
        )

    # -- recompute ------------------------------------------------------------------------------
    def _tables(self, b: int) -> FloatArray:
        if b not in self._dirty:
            raise InputError(f"base station {b} has no tables (active: {self.active})")
        return self.bs_xyz_m[b]

    def _recompute(self, b: int, cols: NDArray[np.int64]) -> None:
        if cols.size == 0:
            return
        kernel = recompute_columns_serial if cols.size < SERIAL_COLUMNS else recompute_columns
        kernel(self._inputs(), self.bs_xyz_m[b], self.x_m, self.y_m, self.z_m, cols, self._p_los[b])
        nz = self.z_m.size
        p = self._p_los[b].reshape(-1, nz)[cols]
        c_l = self.capacity_los_bps[b].reshape(-1, nz)[cols].astype(np.float64)
        c_n = self.capacity_nlos_bps[b].reshape(-1, nz)[cols].astype(np.float64)
        self._exp_capacity[b].reshape(-1, nz)[cols] = p * c_l + (1.0 - p) * c_n
        v_l = self.speed_los_mps[b].reshape(-1, nz)[cols].astype(np.float64)
        v_n = self.speed_nlos_mps[b].reshape(-1, nz)[cols].astype(np.float64)
        self._exp_speed[b].reshape(-1, nz)[cols] = p * v_l + (1.0 - p) * v_n
        self._exp_slowness[b].reshape(-1, nz)[cols] = p / v_l + (1.0 - p) / v_n

    def flush(self, b: int | None = None) -> int:
        """Recompute every pending column (of BS ``b``, or of all active BSs); returns how many."""
        total = 0
        for bb in self.active if b is None else (b,):
            self._tables(bb)
            cols = np.flatnonzero(self._dirty[bb]).astype(np.int64)
            self._dirty[bb][cols] = 0
            self._recompute(bb, cols)
            total += int(cols.size)
        return total

    def pending(self, b: int) -> int:
        """Columns of BS ``b`` awaiting a recompute."""
        self._tables(b)
        return int(np.count_nonzero(self._dirty[b]))

    # -- whole tables (n_bs, nx, ny, nz); NaN for BSs without tables -----------------------------
    @property
    def p_los(self) -> FloatArray:
        self.flush()
        return self._p_los

    @property
    def expected_capacity_bps(self) -> NDArray[np.float32]:
        self.flush()
        return self._exp_capacity

    @property
    def expected_speed_mps(self) -> NDArray[np.float32]:
        self.flush()
        return self._exp_speed

    @property
    def expected_slowness_s_per_m(self) -> NDArray[np.float32]:
        self.flush()
        return self._exp_slowness

    # -- queries --------------------------------------------------------------------------------
    def _check_points(self, xyz: FloatArray, name: str) -> FloatArray:
        p = np.asarray(xyz, dtype=np.float64)
        if p.shape[-1:] != (3,):
            raise InputError(f"{name} must have shape (..., 3), got {p.shape}")
        if not np.all(np.isfinite(p)):
            raise InputError(f"{name} contains NaN or infinity")
        lo = np.array([self.x_m[0], self.y_m[0], self.z_m[0]])
        hi = np.array([self.x_m[-1], self.y_m[-1], self.z_m[-1]])
        if p.size and (np.any(p < lo) or np.any(p > hi)):
            raise InputError(
                f"{name} outside the radio-map grid [{lo[0]}, {hi[0]}] x [{lo[1]}, {hi[1]}] x [{lo[2]}, {hi[2]}] m"
            )
        return p

    def _interp(self, table: NDArray[np.floating], flat: FloatArray) -> FloatArray:
        out = np.empty(flat.shape[0])
        interpolate(self.x_m, self.y_m, self.z_m, np.ascontiguousarray(table, dtype=np.float64), flat, out)
        return out

    def query(self, b: int, xyz: FloatArray) -> PlosQuery:
        """P(LoS), E[C], E[v] and E[1/v] trilinear in BS ``b``'s tables at points (..., 3)."""
        self._tables(b)
        p = self._check_points(xyz, "xyz")
        flat = np.ascontiguousarray(p.reshape(-1, 3))
        self._recompute(b, take_dirty_corners(self.x_m, self.y_m, flat, self._dirty[b]))
        shape = p.shape[:-1]
        vals = [
            self._interp(t[b], flat).reshape(shape)
            for t in (self._p_los, self._exp_capacity, self._exp_speed, self._exp_slowness)
        ]
        return PlosQuery(*vals)

    def state_speeds_mps(self, b: int, xyz: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The speed model's limits in LoS and in NLoS (trilinear in the static tables) at points."""
        self._tables(b)
        if self.speed_model is None:
            raise InputError("the probabilistic radio map was built without a speed model")
        p = self._check_points(xyz, "xyz")
        flat = np.ascontiguousarray(p.reshape(-1, 3))
        shape = p.shape[:-1]
        return (
            self._interp(self.speed_los_mps[b], flat).reshape(shape),
            self._interp(self.speed_nlos_mps[b], flat).reshape(shape),
        )

    def los_probability(self, b: int, xyz: FloatArray) -> FloatArray:
        """P(LoS) of the segments from BS ``b`` to arbitrary points (..., 3), each traversed
        exactly (not interpolated); points need not lie in the grid's volume, only at or above
        the ground."""
        bs = self._tables(b)
        p = np.asarray(xyz, dtype=np.float64)
        if p.shape[-1:] != (3,) or not np.all(np.isfinite(p)) or (p.size and float(p[..., 2].min()) < 0):
            raise InputError("xyz must be finite points (..., 3) at or above the ground")
        flat = np.ascontiguousarray(p.reshape(-1, 3))
        out = np.empty(flat.shape[0])
        kernel = point_probabilities_serial if flat.shape[0] < SERIAL_COLUMNS else point_probabilities
        kernel(self._inputs(), bs, flat, out)
        return out.reshape(p.shape[:-1])

    # -- updates --------------------------------------------------------------------------------
    def update(
        self, explored: ExploredMap, changed_ix: NDArray[np.intp], changed_iy: NDArray[np.intp]
    ) -> int:
        """Take the changed cells' bounds from ``explored``; mark the columns they can affect.

        Returns the number of (BS, column) pairs newly marked (recomputed when next read).
        Cells not listed are not read.
        """
        if explored.shape != self.shape_cells or abs(explored.cell_m - self.cell_m) > 1e-9:
            raise InputError(f"explored map is {explored.shape} x {explored.cell_m} m, the map's is "
                             f"{self.shape_cells} x {self.cell_m} m")  # fmt: skip
        ix = np.asarray(changed_ix, dtype=np.int64).ravel()
        iy = np.asarray(changed_iy, dtype=np.int64).ravel()
        if ix.shape != iy.shape:
            raise InputError("changed_ix and changed_iy must have the same length")
        if ix.size == 0:
            return 0
        nx, ny = self.shape_cells
        if ix.min() < 0 or iy.min() < 0 or ix.max() >= nx or iy.max() >= ny:
            raise InputError("changed cell index outside the map")
        moved = (self._lower[ix, iy] != explored.lower_m[ix, iy]) | (
            self._upper[ix, iy] != explored.upper_m[ix, iy]
        )
        ix, iy = ix[moved], iy[moved]
        if ix.size == 0:
            return 0
        self._lower[ix, iy] = explored.lower_m[ix, iy]
        self._upper[ix, iy] = explored.upper_m[ix, iy]
        if self._bsz:
            blocks = np.unique((ix // self._bsz) * self._blk_lot.shape[1] + iy // self._bsz)
            self._refresh_blocks(blocks // self._blk_lot.shape[1], blocks % self._blk_lot.shape[1])
        touch_ix, touch_iy = [ix], [iy]
        groups = np.unique(self._lots[ix, iy])
        groups = groups[groups != NO_LOT]
        if groups.size:
            order, starts = self._lot_cells
            t_order, t_starts = self._lot_touch
            lo_f, up_f = self._lower.ravel(), self._upper.ravel()
            cap = self.prior.lot_cap_m
            for g in groups:
                cells = order[starts[g] : starts[g + 1]]
                lo = float(lo_f[cells].max())
                hi = max(min(float(up_f[cells].min()), float(cap[g])), lo)
                if lo != self._lot_lo[g] or hi != self._lot_hi[g]:
                    self._lot_lo[g], self._lot_hi[g] = lo, hi
                    t = t_order[t_starts[g] : t_starts[g + 1]]
                    touch_ix.append(t // ny)
                    touch_iy.append(t % ny)
        cx = np.concatenate(touch_ix)
        cy = np.concatenate(touch_iy)
        total = 0
        for b in self.active:
            cols = self._columns[b].affected(self.cell_m, cx, cy)
            dirty = self._dirty[b]
            total += int(np.count_nonzero(dirty[cols] == 0))
            dirty[cols] = 1
        return total
