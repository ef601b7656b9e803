"""What fills the radio map's tables and how they are indexed: grid axes and CSI direction bins,
the link model, and the link budget's own tables.

**Grid and bins.** :func:`grid_axis` gives the axes; :func:`direction_bins` the flat BS-centred
(azimuth, elevation) CSI bin of each point.

**Link model** (gain per geometry and state, capacity). The radio map only needs two
vectorised functions, so the channel is a parameter:

- ``gain_db(bs_xyz (3,), uav_xyz (..., 3), los (...) bool) -> (...) dB`` — channel gain
  ``-PL + G_bs + G_uav`` with the LoS or NLoS path loss;
- ``capacity_bps(gain_db (...)) -> (...) bit/s`` — uplink capacity at that gain;
- optionally ``gain_tables_db(bs_xyz, uav_xyz) -> (LoS, NLoS)``: ``gain_db`` of both states at
  once (the comm model's is compiled), which the radio map uses for its tables when present;
- ``path_loss_db(bs_xyz, uav_xyz, los) -> (...) dB`` and ``bs_antenna_gain_db(bs_xyz, uav_xyz)
  -> (...) dBi`` (best sector) — the link budget's terms, for the radio map's per-cell tables of
  them (:meth:`RadioMap.link_budget_tables`); a model without them still gives gain and capacity;
- optionally ``offset_gains(bs_xyz) -> OffsetGains | None``: the gains from that BS as a
  function of the point-minus-BS offset and the heights alone (where they are one), so that a
  :class:`~ecaaf.mapping.radiomap.bank.LinkTableBank` can cut every BS's tables out of one
  table over offsets;
- optionally ``name``: how a saved map records it (else the class name).

The real model is ``ecaaf.comm.link`` (wired by :func:`comm_link_model`, named ``"comm"``). Its
UAV antenna gain may depend on more than the BS and the point: an ``aimed`` antenna points at
the mission's serving BS (``aim_xyz``), so BS b's table holds b seen through that beam -- valid
for every mission with that serving BS, which is fixed for a mission. Without ``aim_xyz`` each
BS's table aims at that BS (each taken as the serving one): right for the serving BS's table
and for uplink capacities, not for the other BSs' tables of a map that predicts interference.
:class:`FreeSpaceLinkModel` is a deliberately simple stand-in for tests and geometry-only
benchmarks: free-space path loss, a fixed NLoS excess loss, isotropic antennas and the
scenario's uplink budget (named ``"free-space"``). Its numbers are not the paper's channel. A map
read back from a file keeps its link model's name only (:class:`RecordedLinkModel`): its tables
hold the values.

**Link-budget tables.** Channel gain is ``g = -PL(state) + G_BS + G_UAV`` (:mod:`ecaaf.comm.link`);
the radio map's planning tables hold ``g`` and the capacity it allows. Its terms are tables too:
``path_loss_los_db`` / ``path_loss_nlos_db`` (TR 36.777 UMa-AV, or the link model's own) and
``bs_gain_db`` (best sector, dBi), per BS on the map's grid, float32 (:func:`link_budget_tables`).
They depend on geometry only, so the map computes them once, on first use (a mission's planner
never reads them), and selects the path loss by the current ``state`` as it does the gain.
Queries at arbitrary points interpolate the state's table trilinearly, exactly as gain and
capacity are.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import ClassVar, Protocol

import numba
import numpy as np
from numpy.typing import NDArray

from ecaaf.config import Scenario
from ecaaf.errors import InputError


# -- grid axes and CSI direction bins ---------------------------------------------------------
def grid_axis(lo_m: float, hi_m: float, step_m: float) -> NDArray[np.float64]:
    """lo, lo + step, ... up to hi (hi appended when the step does not divide the span)."""
    n = math.floor((hi_m - lo_m) / step_m + 1e-9)
    ax = lo_m + np.arange(n + 1, dtype=np.float64) * step_m
    if hi_m - ax[-1] > 1e-9:
        ax = np.append(ax, hi_m)
    return ax


def direction_bins(
    bs_xyz: NDArray[np.float64], xyz: NDArray[np.float64], az_bin_deg: float, el_bin_deg: float
) -> NDArray[np.int32]:
    """Flat (azimuth, elevation) bin of each point seen from the BS: ia * n_el + ie.

    Azimuth ``degrees(atan2(dy, dx)) mod 360`` in bins of ``az_bin_deg``, elevation
    ``degrees(atan2(dz, hypot(dx, dy))) + 90`` in bins of ``el_bin_deg`` (last bins closed).
    Compiled (one point per step of the mission, whole grids when a map is built); the same
    operations as the vectorised formula, tested equal.
    """
    p = np.asarray(xyz, dtype=np.float64)
    flat = np.ascontiguousarray(p.reshape(-1, 3))
    bs = np.ascontiguousarray(np.asarray(bs_xyz, dtype=np.float64).reshape(3))
    return _bins(bs, flat, float(az_bin_deg), float(el_bin_deg)).reshape(p.shape[:-1])


@numba.njit(cache=True)
def _bins(
    bs: NDArray[np.float64], pts: NDArray[np.float64], az_bin: float, el_bin: float
) -> NDArray[np.int32]:
    n_az, n_el = math.ceil(360.0 / az_bin), math.ceil(180.0 / el_bin)
    out = np.empty(pts.shape[0], dtype=np.int32)
    for k in range(pts.shape[0]):
        dx, dy, dz = pts[k, 0] - bs[0], pts[k, 1] - bs[1], pts[k, 2] - bs[2]
        az = np.degrees(math.atan2(dy, dx)) % 360.0
        el = np.degrees(math.atan2(dz, math.hypot(dx, dy)))
        ia = min(math.floor(az / az_bin), n_az - 1)
        ie = min(math.floor((el + 90.0) / el_bin), n_el - 1)
        out[k] = ia * n_el + ie
    return out


# -- link models --------------------------------------------------------------------------------
class LinkModel(Protocol):
    def gain_db(
        self, bs_xyz: NDArray[np.float64], uav_xyz: NDArray[np.float64], los: NDArray[np.bool_]
    ) -> NDArray[np.float64]: ...

    def capacity_bps(self, gain_db: NDArray[np.float64]) -> NDArray[np.float64]: ...


class LinkBudgetModel(LinkModel, Protocol):
    """A link model that also gives the budget's terms (gain = -PL + G_BS + G_UAV)."""

    def path_loss_db(
        self, bs_xyz: NDArray[np.float64], uav_xyz: NDArray[np.float64], los: NDArray[np.bool_]
    ) -> NDArray[np.float64]: ...

    def bs_antenna_gain_db(
        self, bs_xyz: NDArray[np.float64], uav_xyz: NDArray[np.float64]
    ) -> NDArray[np.float64]: ...


@dataclass(frozen=True)
class FreeSpaceLinkModel:
    """FSPL(d) = 20 log10(d) + 20 log10(f_GHz) + 32.45 dB (d >= 1 m), plus ``nlos_excess_db`` in NLoS.

    Capacity: ``B log2(1 + SNR)``, SNR = P_tx + gain - (N0 + 10 log10 B + NF_bs + margin), the
    margin at the non-serving cells' load (``ecaaf.comm.link.loaded_uplink_margin_db``).
    """

    name: ClassVar[str] = "free-space"
    carrier_ghz: float = 2.0
    nlos_excess_db: float = 20.0
    tx_power_dbm: float = 30.0
    bandwidth_hz: float = 1.0e6
    noise_dbm: float = -174.0 + 60.0 + 5.0

    @classmethod
    def from_scenario(cls, scenario: Scenario, nlos_excess_db: float = 20.0) -> FreeSpaceLinkModel:
        from ecaaf.comm.link import loaded_uplink_margin_db

        r = scenario.radio
        noise = (
            r.noise_psd_dbm_per_hz
            + 10 * np.log10(r.uplink_bandwidth_hz)
            + r.bs_noise_figure_db
            + loaded_uplink_margin_db(scenario)
        )
        return cls(
            r.carrier_ghz, nlos_excess_db, scenario.uav.tx_power_dbm, r.uplink_bandwidth_hz, float(noise)
        )

    def gain_db(
        self, bs_xyz: NDArray[np.float64], uav_xyz: NDArray[np.float64], los: NDArray[np.bool_]
    ) -> NDArray[np.float64]:
        return np.asarray(-self.path_loss_db(bs_xyz, uav_xyz, los), dtype=np.float64)

    def path_loss_db(
        self, bs_xyz: NDArray[np.float64], uav_xyz: NDArray[np.float64], los: NDArray[np.bool_]
    ) -> NDArray[np.float64]:
        d = np.maximum(np.linalg.norm(np.asarray(uav_xyz, dtype=float) - bs_xyz, axis=-1), 1.0)
        fspl = 20 * np.log10(d) + 20 * np.log10(self.carrier_ghz) + 32.45
        return np.asarray(fspl + np.where(los, 0.0, self.nlos_excess_db), dtype=np.float64)

    def bs_antenna_gain_db(
        self, bs_xyz: NDArray[np.float64], uav_xyz: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Isotropic antennas: 0 dBi."""
        return np.zeros(np.broadcast_shapes(np.shape(bs_xyz), np.shape(uav_xyz))[:-1])

    def capacity_bps(self, gain_db: NDArray[np.float64]) -> NDArray[np.float64]:
        snr_db = self.tx_power_dbm + np.asarray(gain_db, dtype=float) - self.noise_dbm
        return np.asarray(self.bandwidth_hz * np.log2(1.0 + 10.0 ** (snr_db / 10.0)), dtype=np.float64)


@dataclass(frozen=True)
class RecordedLinkModel:
    """The link model of a radio map read from a file: its name only (the tables hold its values;
    a loaded map never needs the model again)."""

    name: str

    def _absent(self) -> InputError:
        return InputError(f"link model {self.name!r} of a radio map read from a file is not stored")

    def gain_db(
        self, bs_xyz: NDArray[np.float64], uav_xyz: NDArray[np.float64], los: NDArray[np.bool_]
    ) -> NDArray[np.float64]:
        raise self._absent()

    def capacity_bps(self, gain_db: NDArray[np.float64]) -> NDArray[np.float64]:
        raise self._absent()


@dataclass(frozen=True)
class OffsetGains:
    """A link model's gains from a BS, seen as a function of the offset (x - x_b, y - y_b) and
    the two heights (the model's ``offset_gains``).

    ``gain_tables_db(bs_xyz (3,), pts (n, 3)) -> (LoS, NLoS)`` gives them from a BS of the same
    height anywhere: at points whose offsets (``pts - bs_xyz``, as computed in float64) equal
    those of the original BS's points, the same bits; NaN where the compiled kernel does not take
    a link (the caller then computes the tables itself). ``capacity_bps``: the model's
    ``capacity_bps``, elementwise (each capacity a function of its gain alone, whatever the
    array around it). ``key``: equal keys, equal functions."""

    key: bytes
    gain_tables_db: Callable[
        [NDArray[np.float64], NDArray[np.float64]], tuple[NDArray[np.float64], NDArray[np.float64]]
    ]
    capacity_bps: Callable[[NDArray[np.float64]], NDArray[np.float64]]


def link_model_name(link: LinkModel) -> str:
    """The name a saved map records for ``link`` (its ``name``, else its class name)."""
    return str(getattr(link, "name", type(link).__name__))


def comm_link_model(scenario: Scenario, aim_xyz: NDArray[np.float64] | None = None) -> LinkModel:
    """The real channel: ``ecaaf.comm.link.channel_gain_db`` / ``uplink_capacity_bps``, an aimed
    UAV antenna pointed at ``aim_xyz`` (the serving BS; None: each BS's own, see above).

    This is the one place where the radio map meets ``ecaaf.comm``.
    """
    from ecaaf.comm import antenna, link

    aim = None if aim_xyz is None else np.array(aim_xyz, dtype=np.float64).reshape(3)
    params = link.link_parameters(scenario, aim)

    class _CommLink:
        name = "comm"

        def gain_db(
            self, bs_xyz: NDArray[np.float64], uav_xyz: NDArray[np.float64], los: NDArray[np.bool_]
        ) -> NDArray[np.float64]:
            return np.asarray(link.channel_gain_db(bs_xyz, uav_xyz, los, scenario, aim), dtype=np.float64)

        def capacity_bps(self, gain_db: NDArray[np.float64]) -> NDArray[np.float64]:
            return np.asarray(link.uplink_capacity_bps(gain_db, scenario), dtype=np.float64)

        def gain_tables_db(
            self, bs_xyz: NDArray[np.float64], uav_xyz: NDArray[np.float64]
        ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
            """(LoS, NLoS) ``gain_db`` at every point, compiled (same bits); points the kernel
            does not take go through ``gain_db``, which names what is out of range."""
            pts = np.ascontiguousarray(np.asarray(uav_xyz, dtype=np.float64).reshape(-1, 3))
            bs = np.ascontiguousarray(np.asarray(bs_xyz, dtype=np.float64).reshape(3))
            g_los, g_nlos = link.gain_tables_db(bs, pts, params)
            shape = np.shape(uav_xyz)[:-1]
            if np.isnan(g_los).any() or np.isnan(g_nlos).any():
                return self.gain_db(bs_xyz, uav_xyz, np.full(shape, True)), self.gain_db(
                    bs_xyz, uav_xyz, np.full(shape, False)
                )
            return g_los.reshape(shape), g_nlos.reshape(shape)

        def offset_gains(self, bs_xyz: NDArray[np.float64]) -> OffsetGains | None:
            """The kernel's gains from ``bs_xyz`` as a function of the offset: the points enter it
            only as ``x - x_b``, ``y - y_b`` and their height, but for an ``aimed`` antenna aimed
            at another BS (then None). Aimed at this BS or at each link's own BS, the UAV gain is
            the beam's peak either way: the parameters of the latter serve any BS."""
            bs = np.asarray(bs_xyz, dtype=np.float64).reshape(3)
            if scenario.uav.antenna == "aimed" and aim is not None and not np.array_equal(aim, bs):
                return None
            own = link.link_parameters(scenario, None)
            key = b"comm" + own.tobytes() + bs[2:].tobytes()

            def tables(
                b: NDArray[np.float64], pts: NDArray[np.float64]
            ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
                return link.gain_tables_db(
                    np.ascontiguousarray(b, dtype=np.float64), np.ascontiguousarray(pts), own
                )

            return OffsetGains(key, tables, self.capacity_bps)  # numpy ufuncs: elementwise

        def path_loss_db(
            self, bs_xyz: NDArray[np.float64], uav_xyz: NDArray[np.float64], los: NDArray[np.bool_]
        ) -> NDArray[np.float64]:
            return np.asarray(link.link_path_loss_db(bs_xyz, uav_xyz, los, scenario), dtype=np.float64)

        def bs_antenna_gain_db(
            self, bs_xyz: NDArray[np.float64], uav_xyz: NDArray[np.float64]
        ) -> NDArray[np.float64]:
            return np.asarray(antenna.bs_gain_dbi(bs_xyz, uav_xyz, scenario.radio), dtype=np.float64)

    return _CommLink()


# -- link-budget tables -------------------------------------------------------------------------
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


def gives_link_budget(link: LinkModel) -> bool:
    """Does ``link`` give the link budget's terms (``path_loss_db``, ``bs_antenna_gain_db``)?"""
    return (
        getattr(link, "path_loss_db", None) is not None
        and getattr(link, "bs_antenna_gain_db", None) is not None
    )


def link_budget_tables(
    link: LinkModel,
    bs_xyz_m: NDArray[np.float64],
    x_m: NDArray[np.float64],
    y_m: NDArray[np.float64],
    z_m: NDArray[np.float64],
    active: Sequence[int],
) -> LinkBudgetTables:
    """Path loss (LoS and NLoS) and best-sector BS gain of ``link`` on the grid, for the ``active``
    BSs (NaN for the others); ``link`` must give ``path_loss_db`` and ``bs_antenna_gain_db``."""
    pl_fn = getattr(link, "path_loss_db", None)
    g_fn = getattr(link, "bs_antenna_gain_db", None)
    if pl_fn is None or g_fn is None:
        raise InputError(f"link model {type(link).__name__} gives no path_loss_db / bs_antenna_gain_db")
    shape = (bs_xyz_m.shape[0], x_m.size, y_m.size, z_m.size)
    pl_los, pl_nlos, g_bs = (np.full(shape, np.nan, np.float32) for _ in range(3))
    pts = np.stack(np.meshgrid(x_m, y_m, z_m, indexing="ij"), axis=-1)
    for b in active:
        bs = bs_xyz_m[b]
        pl_los[b] = pl_fn(bs, pts, np.ones(shape[1:], dtype=bool))
        pl_nlos[b] = pl_fn(bs, pts, np.zeros(shape[1:], dtype=bool))
        g_bs[b] = g_fn(bs, pts)
    return LinkBudgetTables(pl_los, pl_nlos, g_bs)
