"""A bank of the radio map's per-BS link tables, cut out of one table over offsets.

A radio map's LoS and NLoS gain tables and CSI direction bins of BS b are functions of the grid
points' offsets from the BS (``x - x_b``, ``y - y_b``, computed in float64) and the heights,
wherever the link model says its gains are (``offset_gains``,
:class:`~ecaaf.mapping.radiomap.tables.OffsetGains`; the bins always are). Two BSs of the same
height whose offsets fall on the same lattice (the same position modulo the grid step) then see
slices of one table over the offsets a BS anywhere in the area can see: (2 nx - 1) x (2 ny - 1)
x nz points, four BS tables' worth, computed once and sliced in a millisecond after that. The
uplink capacities are a function of the gain alone (the model's elementwise ``capacity_bps``):
they come out of the same table.

**Same bits.** A slice is served only when its offsets are exactly (``np.array_equal``) those
of the BS's own grid, axis by axis, and it holds no NaN (a link the compiled kernel does not
take): then the kernel computed every element from the same inputs by the same operations.
Otherwise :meth:`LinkTableBank.tables` answers None and the radio map computes the tables
itself, as without a bank. Gains and capacities are kept as the radio map keeps them (float32,
rounded from the float64 the model computes: elementwise, so the same bits).

**Identity, not state.** An entry is keyed on everything its values depend on: the link model's
``OffsetGains.key`` (its parameters and the BS height), the BS's position modulo the step, the
axes and the bin sizes; a changed city or scenario gets its own entry. The bank is held by
whoever reuses it across missions (the Gymnasium environment across resets), never globally;
it keeps its ``max_entries`` most recently used entries (~30 MB each on the default grid).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ecaaf.errors import InputError
from ecaaf.mapping.radiomap.tables import LinkModel, OffsetGains, direction_bins

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class BsLinkTables:
    """One BS's tables on its map's grid (nx, ny, nz): LoS and NLoS gain, dB, and uplink
    capacity, bit/s (float32, as :class:`~ecaaf.mapping.radiomap.RadioMap` stores them), and the
    flat CSI direction bin of each point."""

    gain_los_db: NDArray[np.float32]
    gain_nlos_db: NDArray[np.float32]
    capacity_los_bps: NDArray[np.float32]
    capacity_nlos_bps: NDArray[np.float32]
    bins: NDArray[np.int32]


def _uniform_step_m(axis: FloatArray) -> float | None:
    """The axis's step if it is uniform to the bit (``axis[0] + i * step``), else None."""
    if axis.size < 2:
        return None
    step = float(axis[1] - axis[0])
    expect = axis[0] + np.arange(axis.size, dtype=np.float64) * step
    return step if step > 0 and np.array_equal(axis, expect) else None


def _lattice(axis: FloatArray, step: float, bs: float) -> tuple[FloatArray, float, int] | None:
    """(offsets lattice axis, the BS's coordinate on it, index of the grid's first point on it)
    or None when the BS lies beyond the axis. The lattice puts the BS at ``axis[0] + phase``."""
    n = axis.size
    k = math.floor((bs - axis[0]) / step)
    if not 0 <= k <= n - 1:
        return None
    phase = bs - axis[0] - k * step
    lattice = axis[0] + np.arange(-(n - 1), n, dtype=np.float64) * step
    return lattice, float(axis[0] + phase), n - 1 - k


class LinkTableBank:
    """Per-BS gain and direction-bin tables cut out of tables over offsets (module docstring).

    Args:
        max_entries: how many offset tables to keep (least recently used dropped first).
    """

    def __init__(self, max_entries: int = 4) -> None:
        if isinstance(max_entries, bool) or not isinstance(max_entries, int) or not 1 <= max_entries <= 64:
            raise InputError(f"max_entries must be an integer in [1, 64], got {max_entries!r}")
        self.max_entries = max_entries
        self._entries: OrderedDict[tuple[object, ...], BsLinkTables] = OrderedDict()
        #: Tables served from an entry / entries computed / requests answered None.
        self.hits = 0
        self.builds = 0
        self.declined = 0

    def __len__(self) -> int:
        return len(self._entries)

    def tables(
        self,
        link: LinkModel,
        bs_xyz_m: FloatArray,
        x_m: FloatArray,
        y_m: FloatArray,
        z_m: FloatArray,
        az_bin_deg: float,
        el_bin_deg: float,
    ) -> BsLinkTables | None:
        """BS ``bs_xyz_m``'s tables on the grid (``x_m``, ``y_m``, ``z_m``), the same bits as
        ``link.gain_tables_db`` and :func:`direction_bins` give on it; None where the bank cannot
        vouch for that (a model without ``offset_gains`` or whose gains depend on the BS's place,
        a non-uniform axis, a BS beyond the grid, offsets that differ in the last bit, a NaN)."""
        bs = np.asarray(bs_xyz_m, dtype=np.float64).reshape(3)
        offset_gains = getattr(link, "offset_gains", None)
        gains: OffsetGains | None = offset_gains(bs) if offset_gains is not None else None
        sx, sy = _uniform_step_m(x_m), _uniform_step_m(y_m)
        lx = _lattice(x_m, sx, float(bs[0])) if sx is not None else None
        ly = _lattice(y_m, sy, float(bs[1])) if sy is not None else None
        if gains is None or lx is None or ly is None:
            self.declined += 1
            return None
        (ax, cx, ox), (ay, cy, oy) = lx, ly
        nx, ny = x_m.size, y_m.size
        if not (
            np.array_equal(x_m - bs[0], ax[ox : ox + nx] - cx)
            and np.array_equal(y_m - bs[1], ay[oy : oy + ny] - cy)
        ):
            self.declined += 1
            return None
        key = (
            gains.key,
            cx,
            cy,
            x_m[0],
            y_m[0],
            sx,
            sy,
            nx,
            ny,
            z_m.tobytes(),
            float(az_bin_deg),
            float(el_bin_deg),
        )
        entry = self._entries.get(key)
        if entry is None:
            entry = self._build(gains, ax, ay, np.array([cx, cy, bs[2]]), z_m, az_bin_deg, el_bin_deg)
            self._entries[key] = entry
            while len(self._entries) > self.max_entries:
                self._entries.popitem(last=False)
        self._entries.move_to_end(key)
        window = (slice(ox, ox + nx), slice(oy, oy + ny))
        cut = BsLinkTables(
            np.ascontiguousarray(entry.gain_los_db[window]),
            np.ascontiguousarray(entry.gain_nlos_db[window]),
            np.ascontiguousarray(entry.capacity_los_bps[window]),
            np.ascontiguousarray(entry.capacity_nlos_bps[window]),
            np.ascontiguousarray(entry.bins[window]),
        )
        if np.isnan(cut.gain_los_db).any() or np.isnan(cut.gain_nlos_db).any():
            self.declined += 1
            return None
        self.hits += 1
        return cut

    def _build(
        self,
        gains: OffsetGains,
        ax: FloatArray,
        ay: FloatArray,
        at_xyz_m: FloatArray,
        z_m: FloatArray,
        az_bin_deg: float,
        el_bin_deg: float,
    ) -> BsLinkTables:
        """The tables of a BS at ``at_xyz_m`` over the whole offsets lattice, read-only."""
        self.builds += 1
        shape = (ax.size, ay.size, z_m.size)
        pts = np.stack(np.meshgrid(ax, ay, z_m, indexing="ij"), axis=-1).reshape(-1, 3)
        g_los, g_nlos = (
            np.asarray(g, dtype=np.float64).reshape(shape) for g in gains.gain_tables_db(at_xyz_m, pts)
        )
        # NaN (a link the kernel does not take) stays NaN in float32; its capacity is never served
        with np.errstate(invalid="ignore"):
            c_los, c_nlos = gains.capacity_bps(g_los), gains.capacity_bps(g_nlos)
        f32 = np.float32
        out = BsLinkTables(
            g_los.astype(f32), g_nlos.astype(f32), np.asarray(c_los).astype(f32), np.asarray(c_nlos).astype(f32),
            direction_bins(at_xyz_m, pts, az_bin_deg, el_bin_deg).reshape(shape),
        )  # fmt: skip
        for a in (out.gain_los_db, out.gain_nlos_db, out.capacity_los_bps, out.capacity_nlos_bps, out.bins):
            a.flags.writeable = False
        return out
