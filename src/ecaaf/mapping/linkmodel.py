"""The link model a radio map is computed with: gain (dB) per geometry and state, capacity.

The radio map only needs two vectorised functions, so the channel is a parameter:

- ``gain_db(bs_xyz (3,), uav_xyz (..., 3), los (...) bool) -> (...) dB`` — channel gain
  ``-PL + G_bs + G_uav`` with the LoS or NLoS path loss;
- ``capacity_bps(gain_db (...)) -> (...) bit/s`` — uplink capacity at that gain;
- optionally ``gain_tables_db(bs_xyz, uav_xyz) -> (LoS, NLoS)``: ``gain_db`` of both states at
  once (the comm model's is compiled), which the radio map uses for its tables when present;
- ``path_loss_db(bs_xyz, uav_xyz, los) -> (...) dB`` and ``bs_antenna_gain_db(bs_xyz, uav_xyz)
  -> (...) dBi`` (best sector) — the link budget's terms, for the radio map's per-cell tables of
  them (:meth:`RadioMap.link_budget_tables`); a model without them still gives gain and capacity.

The real model is ``ecaaf.comm.link`` (wired by :func:`comm_link_model`).
:class:`FreeSpaceLinkModel` is a deliberately simple stand-in for tests and geometry-only
benchmarks: free-space path loss, a fixed NLoS excess loss, isotropic antennas and the
scenario's uplink budget. Its numbers are not the paper's channel.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from ecaaf.config import Scenario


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

    Capacity: ``B log2(1 + SNR)``, SNR = P_tx + gain - (N0 + 10 log10 B + NF_bs + margin).
    """

    carrier_ghz: float = 2.0
    nlos_excess_db: float = 20.0
    tx_power_dbm: float = 30.0
    bandwidth_hz: float = 1.0e6
    noise_dbm: float = -174.0 + 60.0 + 5.0

    @classmethod
    def from_scenario(cls, scenario: Scenario, nlos_excess_db: float = 20.0) -> FreeSpaceLinkModel:
        r = scenario.radio
        noise = (
            r.noise_psd_dbm_per_hz
            + 10 * np.log10(r.uplink_bandwidth_hz)
            + r.bs_noise_figure_db
            + r.uplink_interference_margin_db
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


def comm_link_model(scenario: Scenario) -> LinkModel:
    """The real channel: ``ecaaf.comm.link.channel_gain_db`` / ``uplink_capacity_bps``.

    This is the one place where the radio map meets ``ecaaf.comm``.
    """
    from ecaaf.comm import antenna, link, link_kernel

    params = link_kernel.link_parameters(scenario)

    class _CommLink:
        def gain_db(
            self, bs_xyz: NDArray[np.float64], uav_xyz: NDArray[np.float64], los: NDArray[np.bool_]
        ) -> NDArray[np.float64]:
            return np.asarray(link.channel_gain_db(bs_xyz, uav_xyz, los, scenario), dtype=np.float64)

        def capacity_bps(self, gain_db: NDArray[np.float64]) -> NDArray[np.float64]:
            return np.asarray(link.uplink_capacity_bps(gain_db, scenario), dtype=np.float64)

        def gain_tables_db(
            self, bs_xyz: NDArray[np.float64], uav_xyz: NDArray[np.float64]
        ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
            """(LoS, NLoS) ``gain_db`` at every point, compiled (same bits); points the kernel
            does not take go through ``gain_db``, which names what is out of range."""
            pts = np.ascontiguousarray(np.asarray(uav_xyz, dtype=np.float64).reshape(-1, 3))
            bs = np.ascontiguousarray(np.asarray(bs_xyz, dtype=np.float64).reshape(3))
            g_los, g_nlos = link_kernel.gain_tables_db(bs, pts, params)
            shape = np.shape(uav_xyz)[:-1]
            if np.isnan(g_los).any() or np.isnan(g_nlos).any():
                return self.gain_db(bs_xyz, uav_xyz, np.full(shape, True)), self.gain_db(
                    bs_xyz, uav_xyz, np.full(shape, False)
                )
            return g_los.reshape(shape), g_nlos.reshape(shape)

        def path_loss_db(
            self, bs_xyz: NDArray[np.float64], uav_xyz: NDArray[np.float64], los: NDArray[np.bool_]
        ) -> NDArray[np.float64]:
            return np.asarray(link.link_path_loss_db(bs_xyz, uav_xyz, los, scenario), dtype=np.float64)

        def bs_antenna_gain_db(
            self, bs_xyz: NDArray[np.float64], uav_xyz: NDArray[np.float64]
        ) -> NDArray[np.float64]:
            return np.asarray(antenna.bs_gain_dbi(bs_xyz, uav_xyz, scenario.radio), dtype=np.float64)

    return _CommLink()
