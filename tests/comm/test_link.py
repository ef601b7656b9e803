"""Link budget: noise, SNR, capacity, downlink SINR and the Baseline's expected capacity."""

from __future__ import annotations

import numpy as np
import pytest

from ecaaf.comm.antenna import aimed_peak_gain_dbi, bs_gain_dbi
from ecaaf.comm.link import (
    baseline_expected_uplink_capacity_bps,
    channel_gain_db,
    downlink_capacity_bps,
    downlink_sinr_db,
    elevation_deg,
    noise_power_dbm,
    shannon_capacity_bps,
    uplink_capacity_bps,
    uplink_snr_db,
)
from ecaaf.comm.pathloss import al_hourani_los_probability, fspl_db, uma_av_pathloss_db
from ecaaf.config import RadioConfig, Scenario
from ecaaf.errors import InputError


def _scenario(**radio: float) -> Scenario:
    return Scenario(radio=RadioConfig(**radio))


def test_noise_power_by_hand() -> None:
    # -174 + 10 log10(1e6) + 5 = -109 dBm; 10 MHz with NF 9 dB: -174 + 70 + 9 = -95 dBm.
    assert noise_power_dbm(1e6, 5.0) == pytest.approx(-109.0)
    assert noise_power_dbm(10e6, 9.0) == pytest.approx(-95.0)


def test_uplink_snr_and_capacity_by_hand() -> None:
    sc = _scenario(uplink_bandwidth_hz=1e6, uplink_interference_margin_db=0.0)
    # P = 30 dBm, g = -100 dB -> -70 dBm at the BS; noise -109 dBm -> SNR 39 dB.
    assert uplink_snr_db(-100.0, sc) == pytest.approx(39.0)
    assert uplink_capacity_bps(-100.0, sc) == pytest.approx(1e6 * np.log2(1 + 10**3.9))
    # The margin adds to the noise floor.
    sc_m = _scenario(uplink_bandwidth_hz=1e6, uplink_interference_margin_db=6.0)
    assert uplink_snr_db(-100.0, sc_m) == pytest.approx(33.0)
    # SNR 0 dB is 1 bit/s/Hz; capacity scales with B at fixed SNR.
    assert shannon_capacity_bps(0.0, 2e6) == pytest.approx(2e6)


def test_channel_gain_combines_pathloss_and_antennas() -> None:
    sc = Scenario()
    bs = np.array([0.0, 0.0, 25.0])
    uav = np.array([[200.0, 0.0, 50.0], [0.0, 300.0, 30.0]])
    los = np.array([True, False])
    d2d = np.array([200.0, 300.0])
    # the default UAV antenna is aimed at the link's own BS: its boresight (peak) gain counts
    uav_peak = aimed_peak_gain_dbi(sc.uav.aimed_beamwidth_deg)
    assert uav_peak == pytest.approx(10 * np.log10(41253 / 60.0**2))
    expected = -uma_av_pathloss_db(d2d, uav[:, 2], los, 2.0, 25.0) + bs_gain_dbi(bs, uav, sc.radio) + uav_peak
    np.testing.assert_allclose(channel_gain_db(bs, uav, los, sc), expected)
    g_los = channel_gain_db(bs, uav, np.ones(2, dtype=bool), sc)
    g_nlos = channel_gain_db(bs, uav, np.zeros(2, dtype=bool), sc)
    assert np.all(g_los > g_nlos)


def test_downlink_sinr_by_hand_and_interference_trend() -> None:
    sc = _scenario(downlink_bandwidth_hz=10e6, bs_tx_power_dbm=46.0)
    # Noise at the UAV: -174 + 70 + 9 = -95 dBm. Serving -100 dB -> -54 dBm, no interferer:
    assert downlink_sinr_db(-100.0, np.empty((0,)), sc) == pytest.approx(41.0)
    # One interferer as strong as the serving BS -> SINR just below 0 dB.
    assert downlink_sinr_db(-100.0, np.array([-100.0]), sc) == pytest.approx(
        -10 * np.log10(1 + 10 ** (-4.1)), abs=1e-9
    )
    # Stronger interferers -> lower SINR, monotonically; shape (n_int, ...) broadcasts.
    gi = np.array([[-130.0, -120.0, -110.0, -100.0], [-140.0, -140.0, -140.0, -140.0]])
    sinr = downlink_sinr_db(np.full(4, -100.0), gi, sc)
    assert sinr.shape == (4,)
    assert np.all(np.diff(sinr) < 0)
    assert downlink_capacity_bps(sinr, sc)[0] == pytest.approx(10e6 * np.log2(1 + 10 ** (sinr[0] / 10)))


def test_baseline_belief() -> None:
    sc = Scenario()  # dense_urban
    bs = np.array([0.0, 0.0, 25.0])
    uav = np.array([[300.0, 0.0, 50.0], [30.0, 0.0, 50.0]])
    theta = elevation_deg(bs, uav)
    np.testing.assert_allclose(theta, np.degrees(np.arctan2(25.0, [300.0, 30.0])))
    p = al_hourani_los_probability(theta, "dense_urban")
    d3d = np.linalg.norm(uav - bs, axis=1)
    ant = bs_gain_dbi(bs, uav, sc.radio) + aimed_peak_gain_dbi(sc.uav.aimed_beamwidth_deg)
    c_los = uplink_capacity_bps(ant - fspl_db(d3d, 2.0) - 1.6, sc)
    c_nlos = uplink_capacity_bps(ant - fspl_db(d3d, 2.0) - 23.0, sc)
    got = baseline_expected_uplink_capacity_bps(bs, uav, sc)
    np.testing.assert_allclose(got, p * c_los + (1 - p) * c_nlos)
    assert np.all((c_nlos < got) & (got < c_los))
    # The UAV below the BS uses |elevation|: 10 m at 300 m is as steep as 40 m at 300 m.
    below = baseline_expected_uplink_capacity_bps(bs, np.array([300.0, 0.0, 10.0]), sc)
    assert np.isfinite(below)
    uma = baseline_expected_uplink_capacity_bps(bs, uav, sc, pathloss_model="uma_av")
    assert np.all(uma > 0)
    with pytest.raises(InputError, match="pathloss_model"):
        baseline_expected_uplink_capacity_bps(bs, uav, sc, pathloss_model="cost231")  # type: ignore[arg-type]


def test_bad_input() -> None:
    sc = Scenario()
    with pytest.raises(InputError, match="gain_db"):
        uplink_snr_db(np.nan, sc)
    with pytest.raises(InputError, match="h_ut_m"):
        channel_gain_db(np.array([0.0, 0.0, 25.0]), np.array([10.0, 0.0, 400.0]), True, sc)
    with pytest.raises(InputError, match="bandwidth_hz"):
        shannon_capacity_bps(10.0, -1.0)
