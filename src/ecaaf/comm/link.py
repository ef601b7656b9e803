"""Link budget: channel gain, uplink SNR/capacity, downlink SINR/capacity, the Baseline's belief.

Channel gain (dB) is g = -PL + G_BS + G_UAV: TR 36.777 UMa-AV path loss for the given LoS
state, best-sector BS gain and the UAV antenna gain (:mod:`ecaaf.comm.antenna`). Fast fading
and shadowing are not in g (the radio map stores the mean); draw them separately if needed.

* Uplink (UAV -> serving BS): SNR = P_UAV + g - (N_BS + I_margin), with thermal noise
  N = -174 dBm/Hz + 10 log10 B_UL + NF_BS and an interference-over-thermal margin I_margin
  (``RadioConfig.uplink_interference_margin_db``); C = B_UL log2(1 + SNR).
* Downlink (serving BS -> UAV): SINR = P_BS g_s / (sum_i P_BS g_i + N_UE), N_UE over B_DL
  with the UAV noise figure; every BS transmits ``bs_tx_power_dbm`` on the same carrier
  (full-buffer, frequency-reuse-1 interference from the non-serving BSs).

Baseline belief (paper Sec. V-A: the Baseline estimates the link with the probabilistic LoS
model of Al-Hourani): E[C] = P_LoS C_LoS + (1 - P_LoS) C_NLoS, with P_LoS from the
elevation angle and C_LoS/NLoS from *Al-Hourani's own* path loss FSPL + eta_LoS/NLoS (the model
the Baseline believes in; the UMa-AV option is there for comparison). The elevation angle is
that of the BS-UAV line above the horizontal, |atan2(z_UAV - z_BS, d2D)|: the model's angle
is the steepness of the line, and the UAV may fly below the 25 m BS antenna.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from ecaaf.comm._checks import finite_array, positions
from ecaaf.comm.antenna import _bs_gain, _uav_gain, bs_gain_dbi, uav_gain_dbi
from ecaaf.comm.pathloss import (
    al_hourani_excess_db,
    al_hourani_los_probability,
    fspl_db,
    uma_av_pathloss_db,
)
from ecaaf.config import Scenario
from ecaaf.errors import InputError


def noise_power_dbm(bandwidth_hz: Any, noise_figure_db: Any, noise_psd_dbm_per_hz: float = -174.0) -> Any:
    """Thermal noise power N = PSD + 10 log10 B + NF, dBm."""
    b = finite_array(bandwidth_hz, "bandwidth_hz", 1e-9, 1e12)
    nf = finite_array(noise_figure_db, "noise_figure_db", 0.0, 100.0)
    return noise_psd_dbm_per_hz + 10.0 * np.log10(b) + nf


def shannon_capacity_bps(snr_db: Any, bandwidth_hz: Any) -> NDArray[np.float64]:
    """Shannon capacity C = B log2(1 + 10^(SNR/10)), bit/s."""
    snr = finite_array(snr_db, "snr_db", -400.0, 400.0)
    b = finite_array(bandwidth_hz, "bandwidth_hz", 0.0, 1e12)
    return _shannon(snr, b)


def _shannon(snr_db: Any, bandwidth_hz: Any) -> NDArray[np.float64]:
    """:func:`shannon_capacity_bps` on trusted numbers (the same operations, unchecked)."""
    return np.asarray(bandwidth_hz * np.log2(1.0 + 10.0 ** (snr_db / 10.0)))


def link_path_loss_db(bs_xyz: Any, uav_xyz: Any, los: Any, scenario: Scenario) -> NDArray[np.float64]:
    """PL_UMa-AV (TR 36.777) of the given LoS state between the positions, dB (the PL of
    :func:`channel_gain_db`); shapes broadcast over (..., 3)."""
    bs = positions(bs_xyz, "bs_xyz")
    uav = positions(uav_xyz, "uav_xyz")
    d2d = np.hypot(uav[..., 0] - bs[..., 0], uav[..., 1] - bs[..., 1])
    return uma_av_pathloss_db(d2d, uav[..., 2], los, scenario.radio.carrier_ghz, bs[..., 2])


def channel_gain_db(bs_xyz: Any, uav_xyz: Any, los: Any, scenario: Scenario) -> NDArray[np.float64]:
    """g = -PL_UMa-AV(LoS state) + G_BS(best sector) + G_UAV, dB; shapes broadcast over (..., 3)."""
    bs = positions(bs_xyz, "bs_xyz")
    uav = positions(uav_xyz, "uav_xyz")
    d2d = np.hypot(uav[..., 0] - bs[..., 0], uav[..., 1] - bs[..., 1])
    pl = uma_av_pathloss_db(d2d, uav[..., 2], los, scenario.radio.carrier_ghz, bs[..., 2])
    # the positions are validated above: the antenna gains need not check them again
    return np.asarray(-pl + _bs_gain(bs, uav, scenario.radio) + _uav_gain(uav, bs, scenario.uav))


def uplink_noise_dbm(scenario: Scenario) -> float:
    """Thermal noise plus interference margin at the serving BS over the uplink band, dBm."""
    r = scenario.radio
    n = noise_power_dbm(r.uplink_bandwidth_hz, r.bs_noise_figure_db, r.noise_psd_dbm_per_hz)
    return float(n) + r.uplink_interference_margin_db


def uplink_snr_db(gain_db: Any, scenario: Scenario) -> NDArray[np.float64]:
    """Uplink SNR at the serving BS, dB: P_UAV + g - (N_BS + I_margin)."""
    g = finite_array(gain_db, "gain_db", -400.0, 100.0)
    return _uplink_snr(g, uplink_noise_dbm(scenario), scenario)


def _uplink_snr(gain_db: Any, noise_dbm: float, scenario: Scenario) -> NDArray[np.float64]:
    """:func:`uplink_snr_db` on a trusted gain with the noise computed once by the caller."""
    return np.asarray(scenario.uav.tx_power_dbm + gain_db - noise_dbm)


def uplink_capacity_bps(gain_db: Any, scenario: Scenario) -> NDArray[np.float64]:
    """Uplink Shannon capacity UAV -> serving BS, bit/s."""
    return shannon_capacity_bps(uplink_snr_db(gain_db, scenario), scenario.radio.uplink_bandwidth_hz)


def downlink_sinr_db(
    gain_serving_db: Any, gain_interferers_db: Any, scenario: Scenario
) -> NDArray[np.float64]:
    """Downlink SINR at the UAV, dB; ``gain_interferers_db`` has shape (n_interferers, ...)."""
    gs = finite_array(gain_serving_db, "gain_serving_db", -400.0, 100.0)
    gi = np.asarray(gain_interferers_db, dtype=np.float64)
    if gi.size:
        gi = finite_array(gi, "gain_interferers_db", -400.0, 100.0)
        if gi.ndim == 0:
            gi = gi[None]
    return _downlink_sinr(gs, gi, downlink_noise_mw(scenario), scenario)


def downlink_noise_mw(scenario: Scenario) -> Any:
    """Thermal noise at the UAV over the downlink band, mW."""
    r = scenario.radio
    return 10.0 ** (
        noise_power_dbm(r.downlink_bandwidth_hz, scenario.uav.noise_figure_db, r.noise_psd_dbm_per_hz) / 10.0
    )


def _downlink_sinr(
    gs: Any, gi: NDArray[np.float64], noise_mw: Any, scenario: Scenario
) -> NDArray[np.float64]:
    """:func:`downlink_sinr_db` on trusted gains (``gi`` at least 1-D or empty), noise given."""
    r = scenario.radio
    interference_mw = (
        np.sum(10.0 ** ((r.bs_tx_power_dbm + gi) / 10.0), axis=0) if gi.size else np.zeros(np.shape(gs))
    )
    return np.asarray(r.bs_tx_power_dbm + gs - 10.0 * np.log10(interference_mw + noise_mw))


def downlink_capacity_bps(sinr_db: Any, scenario: Scenario) -> NDArray[np.float64]:
    """Downlink Shannon capacity at the given SINR over the downlink band, bit/s."""
    return shannon_capacity_bps(sinr_db, scenario.radio.downlink_bandwidth_hz)


def elevation_deg(bs_xyz: Any, uav_xyz: Any) -> NDArray[np.float64]:
    """|elevation| of the BS-UAV line above the horizontal, degrees in [0, 90]."""
    bs = positions(bs_xyz, "bs_xyz")
    uav = positions(uav_xyz, "uav_xyz")
    d2d = np.hypot(uav[..., 0] - bs[..., 0], uav[..., 1] - bs[..., 1])
    return np.asarray(np.degrees(np.arctan2(np.abs(uav[..., 2] - bs[..., 2]), d2d)))


def baseline_expected_uplink_capacity_bps(
    bs_xyz: Any,
    uav_xyz: Any,
    scenario: Scenario,
    pathloss_model: Literal["al_hourani", "uma_av"] = "al_hourani",
) -> NDArray[np.float64]:
    """The Baseline's belief: P_LoS C_LoS + (1 - P_LoS) C_NLoS, bit/s (see module docstring)."""
    bs = positions(bs_xyz, "bs_xyz")
    uav = positions(uav_xyz, "uav_xyz")
    env = scenario.city.environment
    p = al_hourani_los_probability(elevation_deg(bs, uav), env)
    antennas = bs_gain_dbi(bs, uav, scenario.radio) + uav_gain_dbi(uav, bs, scenario.uav)
    if pathloss_model == "al_hourani":
        d3d = np.maximum(np.linalg.norm(uav - bs, axis=-1), 1.0)
        fspl = fspl_db(d3d, scenario.radio.carrier_ghz)
        eta_los, eta_nlos = al_hourani_excess_db(env)
        g_los, g_nlos = antennas - fspl - eta_los, antennas - fspl - eta_nlos
    elif pathloss_model == "uma_av":
        g_los = channel_gain_db(bs, uav, np.ones(p.shape, dtype=bool), scenario)
        g_nlos = channel_gain_db(bs, uav, np.zeros(p.shape, dtype=bool), scenario)
    else:
        raise InputError(f"pathloss_model {pathloss_model!r} is unknown; allowed: 'al_hourani', 'uma_av'")
    return np.asarray(
        p * uplink_capacity_bps(g_los, scenario) + (1.0 - p) * uplink_capacity_bps(g_nlos, scenario)
    )
