"""BS sector antenna (TR 38.901 element x downtilted 8-element ULA) and UAV antenna gains."""

from __future__ import annotations

import numpy as np
import pytest

from ecaaf.comm.antenna import (
    array_factor_db,
    bs_gain_dbi,
    bs_sector_gain_dbi,
    element_gain_dbi,
    nadir_peak_gain_dbi,
    serving_sector,
    uav_gain_dbi,
)
from ecaaf.config import RadioConfig, UavConfig
from ecaaf.errors import InputError

RADIO = RadioConfig()


def _sionna_38901_element_db(theta_rad: np.ndarray, phi_rad: np.ndarray) -> np.ndarray:
    """NVlabs/sionna, sionna/channel/tr38901/antenna.py, AntennaElement._radiation_pattern_38901
    (commit 03ced4cf), re-expressed in numpy: returns 10 log10 of its linear power pattern."""
    theta_3db = phi_3db = 65 / 180 * np.pi
    a_max = sla_v = 30
    g_e_max = 8
    a_v = -np.minimum(12 * ((theta_rad - np.pi / 2) / theta_3db) ** 2, sla_v)
    a_h = -np.minimum(12 * (phi_rad / phi_3db) ** 2, a_max)
    return -np.minimum(-(a_v + a_h), a_max) + g_e_max


def test_element_matches_sionna() -> None:
    rng = np.random.default_rng(11)
    theta = rng.uniform(0.0, np.pi, 2000)
    phi = rng.uniform(-np.pi, np.pi, 2000)
    ours = element_gain_dbi(np.degrees(phi), np.degrees(theta), 8.0)
    np.testing.assert_allclose(ours, _sionna_38901_element_db(theta, phi), atol=1e-9)


def test_element_key_points() -> None:
    assert element_gain_dbi(0.0, 90.0) == pytest.approx(8.0)
    assert element_gain_dbi(32.5, 90.0) == pytest.approx(5.0)  # horizontal 3 dB point (HPBW 65 deg)
    assert element_gain_dbi(-32.5, 90.0) == pytest.approx(5.0)
    assert element_gain_dbi(0.0, 90.0 + 32.5) == pytest.approx(5.0)  # vertical 3 dB point
    assert element_gain_dbi(180.0, 90.0) == pytest.approx(-22.0)  # front-to-back limit 30 dB
    assert element_gain_dbi(90.0, 30.0) == pytest.approx(-22.0)  # A_V + A_H capped at 30 dB
    assert element_gain_dbi(360.0 + 10.0, 90.0) == pytest.approx(element_gain_dbi(10.0, 90.0))


def test_array_factor_closed_form_equals_weighted_sum() -> None:
    # |sum_m w_m a_m(theta)|^2 with w_m = 8^-1/2 exp(-j k m d cos(100 deg)), d = lambda/2.
    theta = np.linspace(0.0, 180.0, 721)
    m = np.arange(8)
    kd = np.pi
    w = 8**-0.5 * np.exp(-1j * kd * m * np.cos(np.radians(100.0)))
    a = np.exp(1j * kd * m[None, :] * np.cos(np.radians(theta))[:, None])
    brute = 10 * np.log10(np.maximum(np.abs(a @ w) ** 2, 1e-30))
    ours = array_factor_db(theta, 8, 10.0)
    finite = brute > -60  # nulls: both are -inf-ish, compare elsewhere
    np.testing.assert_allclose(ours[finite], brute[finite], atol=1e-6)
    assert array_factor_db(100.0, 8, 10.0) == pytest.approx(10 * np.log10(8))


def test_sector_gain_boresight_3db_and_back() -> None:
    boresight = 8.0 - 12 * (10 / 65) ** 2 + 10 * np.log10(8)  # 16.75 dBi at the tilt direction
    assert bs_sector_gain_dbi(0.0, 100.0, RADIO) == pytest.approx(boresight)
    assert boresight == pytest.approx(16.75, abs=0.01)
    # The array peak sits within a degree of the tilt and never beats 8 + 10 log10 8 = 17.03 dBi.
    zen = np.linspace(80.0, 120.0, 4001)
    g = bs_sector_gain_dbi(0.0, zen, RADIO)
    assert 16.74 < g.max() <= 8.0 + 10 * np.log10(8)
    assert abs(zen[np.argmax(g)] - 100.0) < 1.0
    # Horizontal 3 dB point of the element.
    assert bs_sector_gain_dbi(32.5, 100.0, RADIO) == pytest.approx(boresight - 3.0)
    # Behind the sector the element is at its 30 dB floor: -22 dBi + array factor.
    assert bs_sector_gain_dbi(180.0, 100.0, RADIO) == pytest.approx(-22.0 + 10 * np.log10(8))
    # A UAV above the BS is outside the main beam (downtilt): much lower gain.
    assert bs_sector_gain_dbi(0.0, 60.0, RADIO) < boresight - 15


def test_sector_selection_and_best_gain() -> None:
    bs = np.array([200.0, 200.0, 25.0])
    d2d = 25.0 / np.tan(np.radians(10.0))  # UE 10 deg below the horizon -> zenith 100 deg
    az = np.array([10.0, 100.0, -100.0, 175.0, 60.0])
    ue = np.stack(
        [bs[0] + d2d * np.cos(np.radians(az)), bs[1] + d2d * np.sin(np.radians(az)), np.zeros(5)], axis=1
    )
    assert list(serving_sector(bs, ue, RADIO)[:4]) == [0, 1, 2, 1]  # boresights [0, 120, -120]
    g = bs_gain_dbi(bs, ue, RADIO)
    expected = [bs_sector_gain_dbi(10.0, 100.0, RADIO), bs_sector_gain_dbi(-20.0, 100.0, RADIO)]
    np.testing.assert_allclose(g[:2], expected, atol=1e-9)
    # Sector edge (60 deg): both neighbours give 8 - 12 (60/65)^2 = -2.2 dB element loss.
    assert g[4] == pytest.approx(bs_sector_gain_dbi(60.0, 100.0, RADIO), abs=1e-9)
    assert g[4] == pytest.approx(16.75 - 12 * (60 / 65) ** 2, abs=0.01)
    # Best sector never below any single sector.
    for b in RADIO.bs_sector_boresights_deg:
        assert np.all(g >= bs_sector_gain_dbi(az - b, 100.0, RADIO) - 1e-12)


def test_uav_isotropic_and_nadir() -> None:
    uav = np.array([[0.0, 0.0, 50.0], [0.0, 0.0, 50.0]])
    peer = np.array([[0.0, 0.0, 0.0], [100.0, 0.0, 50.0]])
    np.testing.assert_array_equal(uav_gain_dbi(uav, peer, UavConfig(antenna="isotropic")), [0.0, 0.0])
    cfg = UavConfig(antenna="nadir", directional_beamwidth_deg=90.0)
    g0 = nadir_peak_gain_dbi(90.0)
    g = uav_gain_dbi(uav, peer, cfg)
    assert g[0] == pytest.approx(g0)  # nadir
    assert g[1] == pytest.approx(g0 - 12.0)  # horizon: 90 deg off nadir = 2 x (HPBW/2)
    # 3 dB down at half the beamwidth off nadir.
    off = np.radians(45.0)
    half = uav_gain_dbi(np.array([0.0, 0.0, 50.0]), np.array([50.0 * np.tan(off), 0.0, 0.0]), cfg)
    assert half == pytest.approx(g0 - 3.0)


def test_nadir_pattern_is_normalised_over_the_sphere() -> None:
    # Independent check: Monte Carlo mean of the linear gain over uniform directions = 1.
    rng = np.random.default_rng(5)
    v = rng.standard_normal((400_000, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    uav = np.zeros(3)
    for hpbw in (40.0, 90.0, 150.0):
        g = uav_gain_dbi(uav, v, UavConfig(antenna="nadir", directional_beamwidth_deg=hpbw))
        assert np.mean(10 ** (g / 10)) == pytest.approx(1.0, rel=0.01)
    assert nadir_peak_gain_dbi(40.0) > nadir_peak_gain_dbi(90.0) > nadir_peak_gain_dbi(150.0)


def test_bad_input() -> None:
    with pytest.raises(InputError, match="coincide"):
        bs_gain_dbi(np.zeros(3), np.zeros(3), RADIO)
    with pytest.raises(InputError, match="NaN"):
        bs_gain_dbi(np.zeros(3), np.array([1.0, np.nan, 3.0]), RADIO)
    with pytest.raises(InputError, match="shape"):
        bs_gain_dbi(np.zeros(2), np.ones(2), RADIO)
    with pytest.raises(InputError, match="zenith_deg"):
        element_gain_dbi(0.0, 200.0)


# --- Independent implementation by the Zeng group (the setup the seed paper cites) ------------
# xuxiaoli-seu/SNARM-UAV-Learning, radio_environment.py (commit 3aabe2ec), functions
# getAntennaGain, getReceivedPower_RicianAndRayleighFastFading (angles) and
# getLargeScalePowerFromBS (sector gains, TR 36.777 UMa path loss), re-expressed below for one
# point with positions in metres (theirs are in km). BS_thetaD = 100 deg, 8 vertical elements.
def _snarm_antenna_gain_db(theta_deg: float, phi_deg: float) -> float:
    wavelength = 3e8 / 2e9
    dv = 0.5 * wavelength
    a3db, am, gemax = 65.0, 30.0, 8.0
    ah = -min(12 * (phi_deg / a3db) ** 2, am)
    av = -min(12 * ((theta_deg - 90) / a3db) ** 2, am)
    felement = np.sqrt(10 ** ((gemax - min(-(ah + av), am)) / 10))
    k = 2 * np.pi / wavelength
    kz = k * np.cos(np.radians(theta_deg))
    steering = np.exp(-1j * np.arange(8) * dv * kz)
    weight = (1 / np.sqrt(8)) * np.exp(-1j * k * np.arange(8) * dv * np.cos(np.radians(100.0)))
    af = np.conjugate(weight) @ steering
    return float(10 * np.log10(np.abs(felement * af) ** 2))


def _snarm_angles_deg(point: np.ndarray, bs: np.ndarray) -> tuple[float, float]:
    horizon = np.hypot(bs[0] - point[0], bs[1] - point[1])
    theta_deg = np.degrees(np.arctan((bs[2] - point[2]) / horizon)) + 90
    phi_deg = np.degrees(np.arctan((point[1] - bs[1]) / (point[0] - bs[0] + 0.00001)))
    if point[1] > bs[1] and point[0] < bs[0]:
        phi_deg += 180
    elif point[1] < bs[1] and point[0] < bs[0]:
        phi_deg -= 180
    return float(theta_deg), float(phi_deg)


def _snarm_best_sector_gain_db(point: np.ndarray, bs: np.ndarray) -> float:
    theta, phi = _snarm_angles_deg(point, bs)
    ref = phi - np.array([-120.0, 0.0, 120.0])
    ref[ref < -180] += 360
    ref[ref > 180] -= 360
    return max(_snarm_antenna_gain_db(theta, float(p)) for p in ref)


def test_bs_gain_matches_zeng_group_implementation() -> None:
    rng = np.random.default_rng(21)
    bs = np.array([200.0, 200.0, 25.0])
    pts = np.stack([rng.uniform(0, 400, 400), rng.uniform(0, 400, 400), rng.uniform(10, 300, 400)], axis=1)
    pts = pts[np.hypot(pts[:, 0] - bs[0], pts[:, 1] - bs[1]) > 1.0]
    ref = np.array([_snarm_best_sector_gain_db(p, bs) for p in pts])
    np.testing.assert_allclose(bs_gain_dbi(bs, pts, RADIO), ref, atol=1e-3)  # their +1e-5 m in atan
    # And per sector on an angle grid, where their code takes (zenith, azimuth) directly.
    for theta in (0.0, 45.0, 80.0, 90.0, 100.0, 120.0, 170.0):
        for phi in (-179.0, -90.0, -32.5, 0.0, 20.0, 64.0, 150.0):
            assert bs_sector_gain_dbi(phi, theta, RADIO) == pytest.approx(
                _snarm_antenna_gain_db(theta, phi), abs=1e-9
            )
