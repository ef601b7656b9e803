"""Path-loss and LoS-probability models against the standards' numbers and independent code."""

from __future__ import annotations

import numpy as np
import pytest

from ecaaf.comm.pathloss import (
    SPEED_OF_LIGHT_MPS,
    al_hourani_los_probability,
    al_hourani_mean_pathloss_db,
    draw_shadow_fading_db,
    fspl_db,
    uma_av_los_probability,
    uma_av_pathloss_db,
    uma_av_shadow_sigma_db,
)
from ecaaf.errors import InputError


def test_uma_av_pathloss_check_values() -> None:
    # parameters.md: fc = 2 GHz, h_UT = 50 m, h_BS = 25 m, TR 36.777 Table B-2.
    d = np.array([100.0, 200.0, 400.0])
    np.testing.assert_allclose(uma_av_pathloss_db(d, 50.0, True), [78.3, 84.7, 91.3], atol=0.05)
    np.testing.assert_allclose(uma_av_pathloss_db(d, 50.0, False), [89.6, 99.6, 109.7], atol=0.05)


def test_uma_av_pathloss_by_hand_at_another_height() -> None:
    # h_UT = 100 m, d2D = 300 m: d3D = sqrt(300^2 + 75^2) = 309.23 m.
    d3d = np.hypot(300.0, 75.0)
    los = 28.0 + 22.0 * np.log10(d3d) + 20.0 * np.log10(2.0)
    nlos = -17.5 + (46.0 - 7.0 * np.log10(100.0)) * np.log10(d3d) + 20.0 * np.log10(40 * np.pi * 2.0 / 3.0)
    assert los == pytest.approx(88.81, abs=0.01)
    assert nlos == pytest.approx(100.65, abs=0.01)
    assert uma_av_pathloss_db(300.0, 100.0, True) == pytest.approx(los)
    assert uma_av_pathloss_db(300.0, 100.0, False) == pytest.approx(nlos)


# ns-3 (nsnam/ns-3-dev-git, src/propagation/test/three-gpp-propagation-loss-model-test-suite.cc,
# ThreeGppUmaPropagationLossModelTestCase): BS at 25 m, UT at 1.5 m, fc = 5 GHz, no shadowing,
# received power for 0 dBm transmitted, i.e. PL = -pr. Their tolerance is 0.05 dB.
NS3_UMA = [
    (10.0, True, 72.9380),
    (100.0, True, 86.2362),
    (1000.0, True, 109.7252),
    (5000.0, True, 137.6794),
    (10.0, False, 82.5131),
    (100.0, False, 106.1356),
    (1000.0, False, 144.7641),
    (5000.0, False, 172.0753),
]


@pytest.mark.parametrize(("d2d_m", "los", "pl_db"), NS3_UMA)
def test_terrestrial_branch_matches_ns3(d2d_m: float, los: bool, pl_db: float) -> None:
    assert uma_av_pathloss_db(d2d_m, 1.5, los, carrier_ghz=5.0) == pytest.approx(pl_db, abs=0.05)


def _sionna_uma_pathloss_db(
    d2d: np.ndarray, h_ut: np.ndarray, los: np.ndarray, fc_hz: float, h_bs: float
) -> np.ndarray:
    """NVlabs/sionna, sionna/channel/tr38901/uma_scenario.py, UMaScenario._compute_pathloss_basic,
    re-expressed in numpy with its random h_E fixed to 1 m (its r = 1 branch)."""
    d3d = np.sqrt(d2d**2 + (h_bs - h_ut) ** 2)
    h_e = 1.0
    d_bp = 4 * (h_bs - h_e) * (h_ut - h_e) * fc_hz / SPEED_OF_LIGHT_MPS
    pl_1 = 28.0 + 22.0 * np.log10(d3d) + 20.0 * np.log10(fc_hz / 1e9)
    pl_2 = (
        28.0
        + 40.0 * np.log10(d3d)
        + 20.0 * np.log10(fc_hz / 1e9)
        - 9.0 * np.log10(d_bp**2 + (h_bs - h_ut) ** 2)
    )
    pl_los = np.where(d2d < d_bp, pl_1, pl_2)
    pl_3 = 13.54 + 39.08 * np.log10(d3d) + 20.0 * np.log10(fc_hz / 1e9) - 0.6 * (h_ut - 1.5)
    return np.where(los, pl_los, np.maximum(pl_los, pl_3))


def _sionna_uma_los_probability(d2d: np.ndarray, h_ut: np.ndarray) -> np.ndarray:
    """NVlabs/sionna, sionna/channel/tr38901/uma_scenario.py, UMaScenario.los_probability."""
    c = np.where(h_ut < 13.0, 0.0, ((np.maximum(h_ut, 13.0) - 13.0) / 10.0) ** 1.5)
    p = (18.0 / d2d + np.exp(-d2d / 63.0) * (1.0 - 18.0 / d2d)) * (
        1.0 + c * 5.0 / 4.0 * (d2d / 100.0) ** 3 * np.exp(-d2d / 150.0)
    )
    return np.where(d2d < 18.0, 1.0, p)


def test_terrestrial_branch_matches_sionna_formulas() -> None:
    rng = np.random.default_rng(7)
    d2d = rng.uniform(10.0, 5000.0, 500)
    h = rng.uniform(1.5, 22.5, 500)
    los = rng.random(500) < 0.5
    ref = _sionna_uma_pathloss_db(d2d, h, los, 2.0e9, 25.0)
    np.testing.assert_allclose(uma_av_pathloss_db(d2d, h, los, 2.0, 25.0), ref, atol=1e-9)
    np.testing.assert_allclose(
        uma_av_los_probability(d2d, h), _sionna_uma_los_probability(d2d, h), atol=1e-12
    )


def test_uma_av_los_probability() -> None:
    # h = 50 m: p1 = 4300 log10 50 - 3800 = 3505.6, d1 = max(460 log10 50 - 700, 18) = 81.5 m.
    p1 = 4300 * np.log10(50) - 3800
    d1 = 460 * np.log10(50) - 700
    assert d1 == pytest.approx(81.53, abs=0.01)
    expected = d1 / 200 + np.exp(-200 / p1) * (1 - d1 / 200)
    assert uma_av_los_probability(200.0, 50.0) == pytest.approx(expected)
    assert expected == pytest.approx(0.9672, abs=1e-4)
    assert uma_av_los_probability(50.0, 50.0) == 1.0  # inside d1
    assert uma_av_los_probability(3000.0, 150.0) == 1.0  # above 100 m
    # Low UT: TR 38.901 with C'(h): C'(20 m) = 0.7^1.5 = 0.5857.
    d = 100.0
    base = 18 / d + np.exp(-d / 63) * (1 - 18 / d)
    assert uma_av_los_probability(d, 20.0) == pytest.approx(base * (1 + 0.7**1.5 * 1.25 * np.exp(-d / 150)))
    # Monotone: farther is less likely LoS, higher is more likely LoS (aerial branch).
    p = uma_av_los_probability(np.array([100.0, 400.0, 1600.0]), 60.0)
    assert np.all(np.diff(p) < 0)
    assert uma_av_los_probability(800.0, 30.0) < uma_av_los_probability(800.0, 90.0)


def test_shadow_sigma() -> None:
    assert uma_av_shadow_sigma_db(50.0, True) == pytest.approx(3.34, abs=0.005)
    assert uma_av_shadow_sigma_db(50.0, False) == 6.0
    assert uma_av_shadow_sigma_db(10.0, True) == 4.0
    rng = np.random.default_rng(3)
    draws = draw_shadow_fading_db(np.full(40_000, 50.0), np.ones(40_000, dtype=bool), rng)
    assert draws.std() == pytest.approx(3.336, rel=0.02)
    assert abs(draws.mean()) < 0.05


def test_fspl() -> None:
    # 20 log10(4 pi d f / c): 1 km at 2 GHz = 98.46 dB; doubling d adds 6.02 dB.
    assert fspl_db(1000.0, 2.0) == pytest.approx(98.46, abs=0.01)
    assert fspl_db(2000.0, 2.0) - fspl_db(1000.0, 2.0) == pytest.approx(20 * np.log10(2))
    assert fspl_db(100.0, 2.4) == pytest.approx(20 * np.log10(100) + 20 * np.log10(2.4) + 32.45, abs=0.01)


# parameters.md check values (urban) and hand evaluations of 1/(1 + a exp(-b(theta - a))).
@pytest.mark.parametrize(
    ("environment", "angles", "expected"),
    [
        ("urban", [5, 10, 20, 45, 90], [0.047, 0.100, 0.354, 0.968, 1.00]),
        ("suburban", [0, 5, 10, 20], [0.0245, 0.1775, 0.6494, 0.9927]),
        ("dense_urban", [10, 30, 60, 90], [0.0618, 0.3728, 0.9416, 0.9977]),
        ("high_rise_urban", [10, 30, 60, 90], [0.0092, 0.0438, 0.3357, 0.8478]),
    ],
)
def test_al_hourani_probability(environment: str, angles: list[float], expected: list[float]) -> None:
    got = al_hourani_los_probability(np.array(angles, dtype=float), environment)
    np.testing.assert_allclose(got, expected, atol=6e-4)


def test_al_hourani_is_degrees_and_mean_pathloss_in_db() -> None:
    # Radians would put 1.57 "deg" at the bottom of the curve: P(1.57) << P(90).
    assert al_hourani_los_probability(90.0, "urban") > 0.999
    assert al_hourani_los_probability(np.pi / 2, "urban") < 0.05
    # eta added in dB: at 90 deg (P ~ 1) the mean loss is FSPL + eta_LoS = FSPL + 1.0 dB.
    assert al_hourani_mean_pathloss_db(100.0, 90.0, "urban", 2.0) == pytest.approx(
        fspl_db(100.0, 2.0) + 1.0, abs=1e-3
    )
    p = float(al_hourani_los_probability(20.0, "urban"))
    assert al_hourani_mean_pathloss_db(300.0, 20.0, "urban", 2.0) == pytest.approx(
        fspl_db(300.0, 2.0) + p * 1.0 + (1 - p) * 20.0
    )


def test_vectorised_broadcasting() -> None:
    d = np.linspace(10, 1000, 7)[:, None]
    h = np.array([10.0, 30.0, 120.0])[None, :]
    out = uma_av_pathloss_db(d, h, np.ones((7, 3), dtype=bool))
    assert out.shape == (7, 3)
    assert out[3, 1] == pytest.approx(uma_av_pathloss_db(float(d[3, 0]), 30.0, True))


def test_clamp_below_10m_is_documented_behaviour() -> None:
    assert uma_av_pathloss_db(0.0, 50.0, True) == pytest.approx(uma_av_pathloss_db(10.0, 50.0, True))
    assert np.isfinite(uma_av_pathloss_db(0.0, 25.0, False))  # UAV level with the BS antenna


@pytest.mark.parametrize(
    ("call", "needle"),
    [
        (lambda: uma_av_pathloss_db(-1.0, 50.0, True), "d2d_m"),
        (lambda: uma_av_pathloss_db(100.0, 301.0, True), "h_ut_m"),
        (lambda: uma_av_pathloss_db(100.0, 1.0, True), "h_ut_m"),
        (lambda: uma_av_pathloss_db(4500.0, 50.0, True), "d2d_m"),
        (lambda: uma_av_pathloss_db(np.nan, 50.0, True), "d2d_m"),
        (lambda: uma_av_pathloss_db(100.0, 50.0, True, carrier_ghz=28.0), "carrier_ghz"),
        (lambda: uma_av_pathloss_db(100.0, 50.0, np.array([0, 2])), "los"),
        (lambda: uma_av_los_probability(100.0, np.inf), "h_ut_m"),
        (lambda: al_hourani_los_probability(30.0, "downtown"), "environment"),
        (lambda: al_hourani_los_probability(-5.0, "urban"), "elevation_deg"),
        (lambda: fspl_db(-3.0, 2.0), "d3d_m"),
    ],
)
def test_bad_input(call, needle: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(InputError, match=needle) as err:
        call()
    assert "\n" not in str(err.value)
    assert "allowed" in str(err.value)


def test_aerial_branch_matches_zeng_group_implementation() -> None:
    # xuxiaoli-seu/SNARM-UAV-Learning, radio_environment.py (commit 3aabe2ec),
    # getLargeScalePowerFromBS: "3GPP TR36.777 Urban Macro Cell model ... UAV height between
    # 22.5m and 300m", re-expressed with positions in metres (theirs in km).
    rng = np.random.default_rng(9)
    d2d = rng.uniform(10.0, 4000.0, 300)
    h = rng.uniform(22.6, 300.0, 300)
    distance = np.sqrt(d2d**2 + (25.0 - h) ** 2)
    fc = 2
    ref_los = 28 + 22 * np.log10(distance) + 20 * np.log10(fc)
    ref_nlos = -17.5 + (46 - 7 * np.log10(h)) * np.log10(distance) + 20 * np.log10(40 * np.pi * fc / 3)
    np.testing.assert_allclose(uma_av_pathloss_db(d2d, h, True), ref_los, atol=1e-9)
    np.testing.assert_allclose(uma_av_pathloss_db(d2d, h, False), ref_nlos, atol=1e-9)


def test_branch_switch_at_22_5_m_matches_the_standards() -> None:
    # Hand values (module docstring): LoS continuous, NLoS +8.1 dB from TR 38.901 to TR 36.777.
    assert uma_av_pathloss_db(200.0, 22.5, True) == pytest.approx(84.644, abs=1e-3)
    assert uma_av_pathloss_db(200.0, 22.6, True) == pytest.approx(84.644, abs=1e-3)
    assert uma_av_pathloss_db(200.0, 22.5, False) == pytest.approx(96.886, abs=1e-3)
    assert uma_av_pathloss_db(200.0, 22.6, False) == pytest.approx(105.000, abs=1e-3)
