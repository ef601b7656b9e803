"""The radio map: per-BS 3D tables of link state, channel gain and uplink capacity (Sec. IV-A).

**Grid.** Axes ``x_m`` (nx,), ``y_m`` (ny,) span the whole area at ``radiomap.xy_step_m``
(0, 2, ..., 400 m by default; the far edge is appended if the step does not divide it),
``z_m`` (nz,) from ``z_min_m`` to ``z_max_m`` at ``z_step_m`` (10, 15, ..., 50 m). All BSs share
these axes; BS b's table in *BS-centred coordinates* is the same table with axes
``x_m - x_b, y_m - y_b, z_m - z_b`` (:meth:`RadioMap.bs_centred_axes`) — a pure translation,
so no resampling error. The CSI bins are BS-centred (azimuth, elevation) directions.

**Tables** (per BS b, index ``[b, ix, iy, iz]``): ``map_state`` (int8, exact tri-state LoS of
the segment BS -> grid point through the explored map, :mod:`ecaaf.geometry.clearance`),
``state`` (``map_state`` after sticky CSI-NLoS directions), ``gain_db`` and ``capacity_bps``
(float32: the link model at the point with the LoS channel for LOS/ASSUMED_LOS and the NLoS
channel for NLOS). ``z_lower_m``/``z_upper_m`` [b, ix, iy] hold the minimum clear altitudes
(+inf above the top layer: every layer blocked; -inf below the lowest: every layer clear).

**Query** at arbitrary points: the state is exact (segment query against the map's bounds,
then the point's own CSI bin), not interpolated; gain and capacity are trilinear
interpolations of the LoS or NLoS table, chosen by that state, so an interpolated value never
mixes a LoS and an NLoS cell.

**Incremental update.** Only columns whose BS ray can touch a changed cell *and* whose
minimum clear altitudes the change can move are recomputed (:mod:`ecaaf.mapping.radiomap.dirty`), by
the same kernel as the build: the result equals a rebuild bit for bit. Lazily: an update marks
the columns dirty, and a column is recomputed when it is next read -- by a table query at a
point whose nearest node lies in it, a CSI correction in its directions, or any read of a whole
table (the public arrays below flush every dirty column first). A dirty column needs no
relevance test (it is recomputed anyway); a clean one's raw maxima are current, so the tests
stay exact. Lazy, because in the ECAAF missions most columns an update touches are touched again
before any query reads them (the field asks for every other node): the case study's ECAAF
mission recomputes 42 k columns, build included, where an eager map recomputes 250 k.

**CSI correction.** ``apply_csi`` takes the BS's CSI-based verdicts at UAV positions. A NLoS
verdict marks the point's (azimuth, elevation) bin for that BS as NLoS for good; every
*assumed-LoS* grid point in a marked bin becomes NLoS, now and after later updates, with no
further estimation. Map proofs win: a proven-LoS point stays LoS, and a NLoS verdict at a point
whose segment the map proves clear is ignored (counted) as an estimator error.

**Link budget.** The path loss of each state and the best-sector BS gain are tables too
(:func:`~ecaaf.mapping.radiomap.tables.link_budget_tables`), computed on first use.

**Files.** :meth:`RadioMap.save` writes a compressed ``.npz`` (no pickles) that
:meth:`RadioMap.load` reads back as a working map (same tables, queries and updates); the arrays
are listed in :data:`SAVED_TABLES` and :data:`SAVED_STATE`.
"""

from __future__ import annotations

import math
import zipfile
import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ecaaf.config import Scenario
from ecaaf.errors import InputError
from ecaaf.geometry.clearance import TIE_TOL_M
from ecaaf.geometry.los import ASSUMED_LOS, LOS, NLOS, SERIAL_SEGMENTS, segment_states
from ecaaf.geometry.traversal import segment_states_parallel, segment_states_serial
from ecaaf.geometry.traversal_aids import (
    BLOCK_CELLS,
    FINE_CELLS,
    FREE_MIN,
    FreeDistance,
    TraversalAids,
    block_maxima,
    refresh_block_maxima,
)
from ecaaf.io import atomic_write
from ecaaf.mapping.explored import ExploredMap
from ecaaf.mapping.radiomap._kernels import (
    POINTS_NONFINITE,
    POINTS_OUTSIDE,
    check_points,
    interpolate_selected,
    nearest_states,
    recompute_columns,
    recompute_columns_serial,
    take_nearest_dirty,
)
from ecaaf.mapping.radiomap.bank import LinkTableBank
from ecaaf.mapping.radiomap.dirty import ColumnIndex
from ecaaf.mapping.radiomap.tables import (
    LinkBudgetTables,
    LinkModel,
    RecordedLinkModel,
    comm_link_model,
    direction_bins,
    gives_link_budget,
    grid_axis,
    link_budget_tables,
    link_model_name,
)
from ecaaf.world.stations import BaseStation

#: Column counts below this are recomputed on the calling thread (no thread-pool wake-up).
SERIAL_COLUMNS = 2048

#: Names of the state codes, as a saved map lists them.
STATE_NAMES = ("LOS", "ASSUMED_LOS", "NLOS")
#: The tables a saved map holds for its readers (documented in :mod:`ecaaf.cli.radiomap_cmd`).
SAVED_TABLES = (
    "x_m", "y_m", "z_m", "bs_xyz_m", "state", "gain_db", "capacity_bps", "path_loss_db", "bs_gain_db",
    "z_lower_m", "z_upper_m", "state_names", "link_model",
)  # fmt: skip
#: What else it holds so that :meth:`RadioMap.load` restores a working map: the bounds it was
#: computed from, the active BSs and CSI bins, the map-based state, both states' tables, the
#: columns' raw clearance maxima (for updates) and the link-budget tables of both states.
SAVED_STATE = (
    "cell_m", "lower_m", "upper_m", "active", "az_bin_deg", "el_bin_deg", "map_state", "sticky_nlos",
    "gain_los_db", "gain_nlos_db", "capacity_los_bps", "capacity_nlos_bps", "raw_lower_m", "raw_upper_m",
    "path_loss_los_db", "path_loss_nlos_db",
)  # fmt: skip
#: The saved tables of the grid's shape (n_bs, nx, ny, nz).
GRID_TABLES = (
    "state", "gain_db", "capacity_bps", "path_loss_db", "bs_gain_db", "map_state", "gain_los_db", "gain_nlos_db",
    "capacity_los_bps", "capacity_nlos_bps", "path_loss_los_db", "path_loss_nlos_db",
)  # fmt: skip
#: Left out when the link model gives no link-budget terms.
OPTIONAL_SAVED = ("path_loss_db", "bs_gain_db", "path_loss_los_db", "path_loss_nlos_db")


@dataclass(frozen=True)
class RadioQuery:
    state: NDArray[np.int8]
    gain_db: NDArray[np.float64]
    capacity_bps: NDArray[np.float64]


@dataclass(frozen=True)
class LinkBudgetQuery:
    state: NDArray[np.int8]
    path_loss_db: NDArray[np.float64]
    bs_gain_db: NDArray[np.float64]


@dataclass(frozen=True)
class CsiCorrection:
    bins_marked: int  # directions newly marked NLoS by this call
    points_corrected: int  # grid points turned from assumed LoS to NLoS
    reports_ignored: int  # NLoS verdicts at points the map proves LoS (estimator errors)


class RadioMap:
    """Per-BS radio-map tables on a shared grid; build with :meth:`build`."""

    def __init__(
        self,
        explored: ExploredMap,
        bs_xyz_m: NDArray[np.float64],
        x_m: NDArray[np.float64],
        y_m: NDArray[np.float64],
        z_m: NDArray[np.float64],
        link: LinkModel,
        az_bin_deg: float,
        el_bin_deg: float,
        active: Sequence[int] | None = None,
        bank: LinkTableBank | None = None,
    ) -> None:
        self.cell_m = float(explored.cell_m)
        self.shape_cells = explored.shape
        self._lower = np.ascontiguousarray(explored.lower_m, dtype=np.float64).copy()
        self._upper = np.ascontiguousarray(explored.upper_m, dtype=np.float64).copy()
        self._bmax_l, self._bmax_u = block_maxima(self._lower, self._upper, BLOCK_CELLS)
        self._fmax_l, self._fmax_u = block_maxima(self._lower, self._upper, FINE_CELLS)
        self._freedist = FreeDistance(self._upper)  # bare-ground squares the traversal jumps over
        self.bs_xyz_m = np.ascontiguousarray(bs_xyz_m, dtype=np.float64).reshape(-1, 3)
        self.x_m, self.y_m, self.z_m = x_m, y_m, z_m
        self.link = link
        self.az_bin_deg, self.el_bin_deg = float(az_bin_deg), float(el_bin_deg)
        nb, shape = self.bs_xyz_m.shape[0], (x_m.size, y_m.size, z_m.size)
        # BSs with tables (all by default): a strategy that only ever asks about its serving BS
        # skips the others' build and every update of theirs (each BS's tables are its own).
        self.active = tuple(range(nb)) if active is None else tuple(sorted({int(b) for b in active}))
        if not self.active or self.active[0] < 0 or self.active[-1] >= nb:
            raise InputError(f"active base stations {active!r} must be a non-empty subset of 0..{nb - 1}")
        cuts = {
            b: bank.tables(link, self.bs_xyz_m[b], x_m, y_m, z_m, az_bin_deg, el_bin_deg)
            if bank is not None
            else None
            for b in self.active
        }
        pts = (
            np.stack(np.meshgrid(x_m, y_m, z_m, indexing="ij"), axis=-1)
            if any(c is None for c in cuts.values())
            else np.empty((0, 3))  # every BS's tables from the bank
        )
        f32 = np.float32
        self.gain_los_db = np.empty((nb, *shape), f32)
        self.gain_nlos_db = np.empty((nb, *shape), f32)
        self.capacity_los_bps = np.empty((nb, *shape), f32)
        self.capacity_nlos_bps = np.empty((nb, *shape), f32)
        self.bins = np.empty((nb, *shape), np.int32)
        n_bins = math.ceil(360.0 / az_bin_deg) * math.ceil(180.0 / el_bin_deg)
        self.sticky_nlos = np.zeros((nb, n_bins), dtype=np.bool_)
        self._columns: dict[int, ColumnIndex] = {}
        both = getattr(link, "gain_tables_db", None)  # both states in one pass, where offered
        for b in self.active:
            bs = self.bs_xyz_m[b]
            cut = cuts[b]
            if cut is not None:
                self.gain_los_db[b], self.gain_nlos_db[b] = cut.gain_los_db, cut.gain_nlos_db
                self.capacity_los_bps[b], self.capacity_nlos_bps[b] = (
                    cut.capacity_los_bps,
                    cut.capacity_nlos_bps,
                )
                self.bins[b] = cut.bins
            else:
                gains = (
                    both(bs, pts)
                    if both is not None
                    else (
                        link.gain_db(bs, pts, np.full(shape, True)),
                        link.gain_db(bs, pts, np.full(shape, False)),
                    )
                )
                for gain, g, cap in ((gains[0], self.gain_los_db, self.capacity_los_bps),
                                     (gains[1], self.gain_nlos_db, self.capacity_nlos_bps)):  # fmt: skip
                    g[b] = gain
                    cap[b] = link.capacity_bps(gain)
                self.bins[b] = direction_bins(bs, pts, az_bin_deg, el_bin_deg)
            self._columns[b] = ColumnIndex(bs, x_m, y_m)
        self._map_state = np.empty((nb, *shape), np.int8)
        self._state = np.empty((nb, *shape), np.int8)
        self._gain_db = np.empty((nb, *shape), f32)
        self._capacity_bps = np.empty((nb, *shape), f32)
        self._z_lower_m = np.empty((nb, x_m.size, y_m.size))
        self._z_upper_m = np.empty((nb, x_m.size, y_m.size))
        self._raw_lower = np.empty((nb, x_m.size, y_m.size))  # running maxima, see column_states
        self._raw_upper = np.empty((nb, x_m.size, y_m.size))
        # Per active BS, its columns (flat i * ny + j) awaiting a recompute: 1 = dirty. The build
        # is lazy too: every column starts dirty and is computed when first read (a mission's
        # planner reads about a quarter of them before the map changes under the rest).
        self._dirty = {b: np.ones(x_m.size * y_m.size, dtype=np.uint8) for b in self.active}
        self._budget: LinkBudgetTables | None = None  # the link-budget tables, once computed
        #: Counts the changes of what :meth:`query_table` answers (columns newly marked for a
        #: recompute, CSI bins newly marked): equal versions, equal table answers at any points.
        self.tables_version = 0

    # -- construction ---------------------------------------------------------------------------
    @classmethod
    def build(
        cls,
        explored: ExploredMap,
        stations: Sequence[BaseStation],
        scenario: Scenario,
        link: LinkModel | None = None,
        active: Sequence[int] | None = None,
        bank: LinkTableBank | None = None,
    ) -> RadioMap:
        """Radio map of ``explored`` for ``stations`` on the scenario's grid.

        ``active``: the indices of the stations that get tables (default all); asking about
        another one is an :class:`InputError`. ``bank``: where the gain and direction-bin tables
        are taken from when it can give them (:mod:`ecaaf.mapping.radiomap.bank`: the same bits).

        ``link`` defaults to the real channel (:func:`comm_link_model`). Raises
        :class:`InputError` for a BS inside a building of the explored map's lower bound, a map
        that does not match the scenario's area, or no stations.
        """
        if len(stations) == 0:
            raise InputError("radio map needs at least one base station")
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
            link if link is not None else comm_link_model(scenario),
            rc.nlos_azimuth_bin_deg,
            rc.nlos_elevation_bin_deg,
            active,
            bank,
        )

    def _refresh_blocks(
        self, ix: NDArray[np.int64], iy: NDArray[np.int64], old_upper: NDArray[np.float64]
    ) -> None:
        """Recompute the block maxima (both levels) of changed cells' blocks; keep the free distances valid."""
        refresh_block_maxima(self._lower, self._upper, ix, iy, self._bmax_l, self._bmax_u, BLOCK_CELLS)
        refresh_block_maxima(self._lower, self._upper, ix, iy, self._fmax_l, self._fmax_u, FINE_CELLS)
        self._freedist.update(self._upper, ix, iy, old_upper)

    def _aids(self) -> TraversalAids:
        """The traversal's aids over the map's bounds, as they stand."""
        return TraversalAids(
            self._bmax_l, self._bmax_u, BLOCK_CELLS, self._fmax_l, self._fmax_u, FINE_CELLS, self._freedist.array,
            FREE_MIN,
        )  # fmt: skip

    def _recompute(self, b: int, cols: NDArray[np.int64]) -> None:
        kernel = recompute_columns_serial if cols.size < SERIAL_COLUMNS else recompute_columns
        kernel(
            self._lower, self._upper, self.cell_m, self.bs_xyz_m[b], self.x_m, self.y_m, self.z_m, cols,
            self.sticky_nlos[b], self.bins[b], self.gain_los_db[b], self.gain_nlos_db[b],
            self.capacity_los_bps[b], self.capacity_nlos_bps[b], self._map_state[b], self._state[b],
            self._gain_db[b], self._capacity_bps[b], self._z_lower_m[b], self._z_upper_m[b],
            self._raw_lower[b], self._raw_upper[b], self._aids(),
        )  # fmt: skip

    def flush(self, b: int | None = None, cols: NDArray[np.int64] | None = None) -> int:
        """Recompute the dirty columns (of BS ``b``, or every active BS; among ``cols``, or all).
        Returns how many. Reads flush by themselves; call it to time or free the pending work."""
        total = 0
        for bb in self.active if b is None else (b,):
            dirty = self._dirty[bb]
            todo = np.flatnonzero(dirty) if cols is None else cols[dirty[cols] != 0]
            if todo.size:
                self._recompute(bb, todo.astype(np.int64, copy=False))
                dirty[todo] = 0
            total += int(todo.size)
        return total

    # -- views ----------------------------------------------------------------------------------
    @property
    def n_bs(self) -> int:
        return int(self.bs_xyz_m.shape[0])

    def bs_centred_axes(self, b: int) -> tuple[NDArray[np.float64], ...]:
        """Axes of BS b's table in BS-centred coordinates (x - x_b, y - y_b, z - z_b), m."""
        bx, by, bz = self._bs(b)
        return self.x_m - bx, self.y_m - by, self.z_m - bz

    @property
    def nbytes(self) -> int:
        """Memory held by the map's arrays, bytes."""
        arrays: list[Any] = [v for v in vars(self).values() if isinstance(v, np.ndarray)]
        if self._budget is not None:  # the link-budget tables, once computed
            arrays += [self._budget.path_loss_los_db, self._budget.path_loss_nlos_db, self._budget.bs_gain_db]
        arrays.append(self._freedist.array)
        arrays += list(self._dirty.values())
        return int(sum(a.nbytes for a in arrays) + sum(c.nbytes for c in self._columns.values()))

    def _bs(self, b: int) -> NDArray[np.float64]:
        if not (isinstance(b, int | np.integer) and 0 <= b < self.n_bs):
            raise InputError(f"base-station index {b!r} out of range 0..{self.n_bs - 1}")
        return self.bs_xyz_m[int(b)]

    def _tables(self, b: int) -> NDArray[np.float64]:
        """BS b's position, checked to have tables in this map."""
        bs = self._bs(b)
        if int(b) not in self._columns:
            raise InputError(
                f"base station {b} has no tables in this radio map (built for {list(self.active)})"
            )
        return bs

    # -- whole tables (read-only views of current values: dirty columns are recomputed first) --
    @property
    def map_state(self) -> NDArray[np.int8]:
        self.flush()
        return self._map_state

    @property
    def state(self) -> NDArray[np.int8]:
        self.flush()
        return self._state

    @property
    def gain_db(self) -> NDArray[np.float32]:
        self.flush()
        return self._gain_db

    @property
    def capacity_bps(self) -> NDArray[np.float32]:
        self.flush()
        return self._capacity_bps

    @property
    def z_lower_m(self) -> NDArray[np.float64]:
        self.flush()
        return self._z_lower_m

    @property
    def z_upper_m(self) -> NDArray[np.float64]:
        self.flush()
        return self._z_upper_m

    def _check_points(self, xyz: NDArray[np.float64], name: str, z_any: bool = False) -> NDArray[np.float64]:
        """``xyz`` as float64 (..., 3), checked finite and inside the map (one compiled pass)."""
        p = np.asarray(xyz, dtype=np.float64)
        if p.shape[-1:] != (3,):
            raise InputError(f"{name} must have shape (..., 3), got {p.shape}")
        zlo, zhi = (0.0, math.inf) if z_any else (float(self.z_m[0]), float(self.z_m[-1]))
        x, y = self.x_m, self.y_m
        code = check_points(np.ascontiguousarray(p.reshape(-1, 3)), x[0], x[-1], y[0], y[-1], zlo, zhi)
        if code == POINTS_NONFINITE:
            raise InputError(f"{name} contains NaN or infinity")
        if code == POINTS_OUTSIDE:
            raise InputError(
                f"{name} outside the radio map [{x[0]}, {x[-1]}] x [{y[0]}, {y[-1]}] x [{zlo}, {zhi}] m"
            )
        return p

    def _segments(self, b: int, p: NDArray[np.float64]) -> NDArray[np.int8]:
        """Map-based states of BS b -> checked points ``p`` (..., 3) (trusted: no re-validation)."""
        p1 = np.ascontiguousarray(p.reshape(-1, 3))
        p0 = np.empty_like(p1)
        p0[:] = self.bs_xyz_m[b]
        out = np.empty(p1.shape[0], dtype=np.int8)
        kernel = segment_states_serial if out.size < SERIAL_SEGMENTS else segment_states_parallel
        kernel(self._lower, self._upper, self.cell_m, p0, p1, out, self._aids())
        return out.reshape(p.shape[:-1])

    # -- queries --------------------------------------------------------------------------------
    def exact_state(self, b: int, xyz: NDArray[np.float64]) -> NDArray[np.int8]:
        """Map-based state at arbitrary points plus the points' own sticky CSI bins."""
        bs = self._tables(b)
        p = self._check_points(xyz, "xyz")
        s = self._segments(b, p)
        sticky = self.sticky_nlos[b][direction_bins(bs, p, self.az_bin_deg, self.el_bin_deg)]
        return np.where((s == ASSUMED_LOS) & sticky, np.int8(NLOS), s).astype(np.int8)

    def _interpolate(self, b: int, p: NDArray[np.float64], state: NDArray[np.int8]) -> RadioQuery:
        """Gain and capacity trilinear in the table ``state`` selects, at checked points ``p``."""
        flat = np.ascontiguousarray(p.reshape(-1, 3))
        gain = np.empty(flat.shape[0])
        cap = np.empty(flat.shape[0])
        interpolate_selected(
            self.x_m, self.y_m, self.z_m, self.gain_los_db[b], self.gain_nlos_db[b],
            self.capacity_los_bps[b], self.capacity_nlos_bps[b], flat, state.reshape(-1), gain, cap,
        )  # fmt: skip
        shape = p.shape[:-1]
        return RadioQuery(state, gain.reshape(shape), cap.reshape(shape))

    def query(self, b: int, xyz: NDArray[np.float64]) -> RadioQuery:
        """State (exact), gain and capacity (trilinear in the state's table) at points (..., 3)."""
        state = self.exact_state(b, xyz)
        return self._interpolate(b, np.asarray(xyz, dtype=np.float64), state)

    def query_table(self, b: int, xyz: NDArray[np.float64]) -> RadioQuery:
        """Fast query for planning: the state of the nearest grid node (CSI corrections
        included), gain and capacity trilinear in that state's table.

        Exact at grid nodes; between them the state is the nearest node's, which is what a
        planner sampling tens of thousands of points per replanning step can afford (the exact
        per-point traversal of :meth:`query` is kept for the UAV's own position).
        """
        self._tables(b)
        p = self._check_points(xyz, "xyz")
        flat = np.ascontiguousarray(p.reshape(-1, 3))
        self.flush(b, take_nearest_dirty(self.x_m, self.y_m, flat, self._dirty[b]))
        state = np.empty(flat.shape[0], dtype=np.int8)
        nearest_states(self.x_m, self.y_m, self.z_m, self._state[b], flat, state)
        return self._interpolate(b, p, state.reshape(p.shape[:-1]))

    # -- link budget ----------------------------------------------------------------------------
    def link_budget_tables(self) -> LinkBudgetTables:
        """Path loss (LoS and NLoS) and best-sector BS gain on the grid, computed on first use."""
        if self._budget is None:
            self._budget = link_budget_tables(
                self.link, self.bs_xyz_m, self.x_m, self.y_m, self.z_m, self.active
            )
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
        """State (exact, as :meth:`query`), path loss and BS gain (trilinear in the state's
        table) at points (..., 3)."""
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

    # -- updates --------------------------------------------------------------------------------
    def update(
        self, explored: ExploredMap, changed_ix: NDArray[np.intp], changed_iy: NDArray[np.intp]
    ) -> int:
        """Take the changed cells' bounds from ``explored`` and recompute affected columns.

        Returns the number of (BS, column) pairs newly marked for a recompute (done when they
        are next read, see the module docstring). Cells not listed are not read.
        """
        if explored.shape != self.shape_cells or abs(explored.cell_m - self.cell_m) > 1e-9:
            raise InputError(f"explored map is {explored.shape} x {explored.cell_m} m, the radio map's is "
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
        old = (self._lower[ix, iy].copy(), self._upper[ix, iy].copy())
        self._lower[ix, iy] = explored.lower_m[ix, iy]
        self._upper[ix, iy] = explored.upper_m[ix, iy]
        new = (self._lower[ix, iy], self._upper[ix, iy])
        self._refresh_blocks(ix, iy, old[1])
        total = 0
        for b in self.active:
            dirty = self._dirty[b]
            before = int(np.count_nonzero(dirty))
            # Dirty columns are marked already: no test (their raw maxima are stale); every
            # clean one's are current.
            self._columns[b].mark_relevant(
                dirty,
                self.cell_m,
                ix,
                iy,
                old,
                new,
                self.bs_xyz_m[b, 2],
                self._raw_lower[b],
                self._raw_upper[b],
                float(self.z_m[-1]) + TIE_TOL_M,  # column_states' z_top
            )
            total += int(np.count_nonzero(dirty)) - before
        if total:
            self.tables_version += 1
        return total

    def apply_csi(
        self, b: int, uav_xyz: NDArray[np.float64], inferred_los: NDArray[np.bool_]
    ) -> CsiCorrection:
        """Apply the BS's CSI verdicts (True = LoS) at UAV positions (..., 3); see module docstring."""
        bs = self._tables(b)
        p = self._check_points(uav_xyz, "uav_xyz", z_any=True)
        verdict = np.asarray(inferred_los)
        if verdict.dtype != np.bool_ or verdict.shape != p.shape[:-1]:
            raise InputError(f"inferred_los must be a bool array of shape {p.shape[:-1]}")
        p_nlos = p[~verdict]
        if p_nlos.size == 0:
            return CsiCorrection(0, 0, 0)
        s = self._segments(b, p_nlos)
        ignored = int(np.count_nonzero(s == LOS))
        bins = np.unique(direction_bins(bs, p_nlos[s != LOS], self.az_bin_deg, self.el_bin_deg))
        new = bins[~self.sticky_nlos[b][bins]]
        if new.size == 0:
            return CsiCorrection(0, 0, ignored)
        # A column's points share one azimuth bin (bin = azimuth * n_el + elevation): only the
        # columns of the new bins' azimuths can hold them. Recompute those if dirty (map_state
        # is read below), then correct their points.
        n_el = math.ceil(180.0 / self.el_bin_deg)
        nz = self.z_m.size
        col_az = self.bins[b][:, :, 0].ravel() // n_el
        cols = np.flatnonzero(np.isin(col_az, np.unique(new // n_el))).astype(np.int64)
        self.flush(b, cols)
        self.sticky_nlos[b][new] = True
        self.tables_version += 1
        hit = np.isin(self.bins[b].reshape(-1, nz)[cols], new) & (
            self._map_state[b].reshape(-1, nz)[cols] == ASSUMED_LOS
        )
        rows, layers = np.nonzero(hit)
        at = (cols[rows], layers)
        self._state[b].reshape(-1, nz)[at] = NLOS
        self._gain_db[b].reshape(-1, nz)[at] = self.gain_nlos_db[b].reshape(-1, nz)[at]
        self._capacity_bps[b].reshape(-1, nz)[at] = self.capacity_nlos_bps[b].reshape(-1, nz)[at]
        return CsiCorrection(int(new.size), int(rows.size), ignored)

    def restore_nlos_bins(self, b: int, marked: NDArray[np.bool_]) -> int:
        """Mark BS ``b``'s CSI bins ``marked`` (bool, one per bin) NLoS for good, as earlier
        :meth:`apply_csi` verdicts did (a saved map's corrections, :mod:`ecaaf.mapping.mapfile`).
        Every column of ``b`` is recomputed when next read, so the tables equal those of a map
        that received the verdicts. Returns the number of bins newly marked."""
        self._tables(b)
        m = np.asarray(marked)
        if m.dtype != np.bool_ or m.shape != self.sticky_nlos[b].shape:
            raise InputError(f"marked must be a bool array of shape {self.sticky_nlos[b].shape}")
        new = m & ~self.sticky_nlos[b]
        if new.any():
            self.sticky_nlos[b] |= new
            self._dirty[b][:] = 1
            self.tables_version += 1
        return int(np.count_nonzero(new))

    # -- files ----------------------------------------------------------------------------------
    def save(self, path: str | Path) -> None:
        """Write the map as a compressed ``.npz`` (numpy, no pickles; pending columns are
        recomputed first): the tables of :data:`SAVED_TABLES` and the state :meth:`load` needs to
        restore a working map (:data:`SAVED_STATE`). The link-budget tables are computed if the
        link model gives them (else ``path_loss_db``, ``bs_gain_db`` and their per-state tables
        are left out)."""
        self.flush()
        budget = self.link_budget_tables() if gives_link_budget(self.link) else None
        arrays: dict[str, Any] = {
            "x_m": self.x_m,
            "y_m": self.y_m,
            "z_m": self.z_m,
            "bs_xyz_m": self.bs_xyz_m,
            "state": self._state,
            "gain_db": self._gain_db,
            "capacity_bps": self._capacity_bps,
            "z_lower_m": self._z_lower_m,
            "z_upper_m": self._z_upper_m,
            "state_names": np.array(STATE_NAMES),
            "link_model": np.array(link_model_name(self.link)),
            "cell_m": np.float64(self.cell_m),
            "lower_m": self._lower,
            "upper_m": self._upper,
            "active": np.array(self.active, dtype=np.int64),
            "az_bin_deg": np.float64(self.az_bin_deg),
            "el_bin_deg": np.float64(self.el_bin_deg),
            "map_state": self._map_state,
            "sticky_nlos": self.sticky_nlos,
            "gain_los_db": self.gain_los_db,
            "gain_nlos_db": self.gain_nlos_db,
            "capacity_los_bps": self.capacity_los_bps,
            "capacity_nlos_bps": self.capacity_nlos_bps,
            "raw_lower_m": self._raw_lower,
            "raw_upper_m": self._raw_upper,
        }
        if budget is not None:
            arrays["path_loss_db"] = np.where(
                self._state == NLOS, budget.path_loss_nlos_db, budget.path_loss_los_db
            )
            arrays["bs_gain_db"] = budget.bs_gain_db
            arrays["path_loss_los_db"] = budget.path_loss_los_db
            arrays["path_loss_nlos_db"] = budget.path_loss_nlos_db

        def write(fh: object) -> None:
            np.savez_compressed(fh, **arrays)  # type: ignore[arg-type]

        atomic_write(Path(path), write)

    @classmethod
    def load(cls, path: str | Path, link: LinkModel | None = None) -> RadioMap:
        """Read a map written by :meth:`save`: the same tables, and queries, CSI corrections and
        updates as the saved map's. ``link``: the link model to keep with it (default: a
        :class:`~ecaaf.mapping.radiomap.tables.RecordedLinkModel` of the saved name; the map's
        tables never need the model again)."""
        p = Path(path)
        if not p.is_file():
            raise InputError(f"radio-map file not found: {p}")
        if not zipfile.is_zipfile(p):  # np.load would take other bytes for a pickle or .npy
            raise InputError(f"{p}: not an ecaaf radio-map file (not an .npz archive)")
        try:
            with np.load(p, allow_pickle=False) as z:
                a = {k: z[k] for k in (*SAVED_STATE, *SAVED_TABLES) if k in z.files}
        except (OSError, ValueError, TypeError, EOFError, zipfile.BadZipFile, zlib.error) as err:
            raise InputError(f"{p}: not an ecaaf radio-map file ({type(err).__name__}: {err})") from None
        required = [k for k in (*SAVED_STATE, *SAVED_TABLES) if k not in OPTIONAL_SAVED]
        missing = [k for k in required if k not in a]
        if missing:
            raise InputError(f"{p}: not an ecaaf radio-map file (no {', '.join(missing)})")
        x, y, z_ax, bs = a["x_m"], a["y_m"], a["z_m"], a["bs_xyz_m"]
        if (
            bs.ndim != 2
            or bs.shape[1:] != (3,)
            or a["lower_m"].ndim != 2
            or a["lower_m"].shape != a["upper_m"].shape
        ):
            raise InputError(f"{p}: bs_xyz_m must be (n_bs, 3) and lower_m/upper_m 2-D of one shape")
        nb = bs.shape[0]
        grid, cols = (nb, x.size, y.size, z_ax.size), (nb, x.size, y.size)
        bad = [k for k in GRID_TABLES if k in a and a[k].shape != grid]
        bad += [k for k in ("z_lower_m", "z_upper_m", "raw_lower_m", "raw_upper_m") if a[k].shape != cols]
        if bad:
            raise InputError(f"{p}: {', '.join(bad)} not of the grid's shape {grid} / {cols}")
        active = tuple(int(b) for b in a["active"])
        if not active or min(active) < 0 or max(active) >= nb:
            raise InputError(f"{p}: active base stations {active} outside 0..{nb - 1}")
        rm = cls.__new__(cls)
        rm.cell_m = float(a["cell_m"])
        rm._lower = np.ascontiguousarray(a["lower_m"], dtype=np.float64)
        rm._upper = np.ascontiguousarray(a["upper_m"], dtype=np.float64)
        rm.shape_cells = (int(rm._lower.shape[0]), int(rm._lower.shape[1]))
        rm._bmax_l, rm._bmax_u = block_maxima(rm._lower, rm._upper, BLOCK_CELLS)
        rm._fmax_l, rm._fmax_u = block_maxima(rm._lower, rm._upper, FINE_CELLS)
        rm._freedist = FreeDistance(rm._upper)
        rm.bs_xyz_m = np.ascontiguousarray(bs, dtype=np.float64)
        rm.x_m, rm.y_m, rm.z_m = x, y, z_ax
        rm.link = link if link is not None else RecordedLinkModel(str(a["link_model"]))
        rm.az_bin_deg, rm.el_bin_deg = float(a["az_bin_deg"]), float(a["el_bin_deg"])
        rm.active = active
        rm.gain_los_db, rm.gain_nlos_db = a["gain_los_db"], a["gain_nlos_db"]
        rm.capacity_los_bps, rm.capacity_nlos_bps = a["capacity_los_bps"], a["capacity_nlos_bps"]
        rm.bins = np.empty(grid, np.int32)
        rm.sticky_nlos = a["sticky_nlos"]
        rm._columns = {}
        pts = np.stack(np.meshgrid(x, y, z_ax, indexing="ij"), axis=-1)
        for b in active:
            rm.bins[b] = direction_bins(rm.bs_xyz_m[b], pts, rm.az_bin_deg, rm.el_bin_deg)
            rm._columns[b] = ColumnIndex(rm.bs_xyz_m[b], x, y)
        rm._map_state, rm._state = a["map_state"], a["state"]
        rm._gain_db, rm._capacity_bps = a["gain_db"], a["capacity_bps"]
        rm._z_lower_m, rm._z_upper_m = a["z_lower_m"], a["z_upper_m"]
        rm._raw_lower, rm._raw_upper = a["raw_lower_m"], a["raw_upper_m"]
        rm._dirty = {b: np.zeros(x.size * y.size, dtype=np.uint8) for b in active}
        rm._budget = None
        rm.tables_version = 0  # versions count one map object's changes, from its load
        if "path_loss_los_db" in a:
            rm._budget = LinkBudgetTables(a["path_loss_los_db"], a["path_loss_nlos_db"], a["bs_gain_db"])
        return rm
