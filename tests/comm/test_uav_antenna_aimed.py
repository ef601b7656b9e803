"""The UAV antenna aimed at the serving BS (TR 38.901 element rotated to the BS, Kraus peak gain),
and isotropic / nadir unchanged."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from ecaaf.comm.antenna import (
    SPHERE_SQ_DEG,
    aimed_peak_gain_dbi,
    direction_deg,
    nadir_peak_gain_dbi,
    uav_gain_dbi,
)
from ecaaf.comm.link import (
    channel_gain_db,
    channel_gains_db,
    downlink_sinr_db,
    link_parameters,
    uplink_capacity_bps,
    uplink_snr_db,
)
from ecaaf.config import UavConfig, scenario_from_dict
from ecaaf.errors import InputError

AIMED = UavConfig(antenna="aimed", aimed_beamwidth_deg=60.0, aimed_side_lobe_db=30.0)
G60 = 10.0 * math.log10(4.0 * math.pi * (180.0 / math.pi) ** 2 / 60.0**2)  # Kraus, by hand: 10.59 dBi


def _hand_38901(theta_deg: float, phi_deg: float, hpbw: float = 60.0, sla: float = 30.0) -> float:
    """TR 38.901 Table 7.3-1 attenuation at LCS angles (theta' zenith, phi' azimuth), dB."""
    a_ev = -min(12.0 * ((theta_deg - 90.0) / hpbw) ** 2, sla)
    a_eh = -min(12.0 * (phi_deg / hpbw) ** 2, sla)
    return -min(-(a_ev + a_eh), sla)


def _hand_lcs_angles(uav: np.ndarray, aim: np.ndarray, peer: np.ndarray) -> tuple[float, float]:
    """TR 38.901 Eqs. (7.1-7), (7.1-8) with alpha = azimuth of the aim, beta = its downtilt,
    gamma = 0: the peer's GCS (theta, phi) seen from the UAV -> LCS (theta', phi'), degrees."""
    a = aim - uav
    alpha = math.atan2(a[1], a[0])
    beta = -math.atan2(a[2], math.hypot(a[0], a[1]))
    d = peer - uav
    theta = math.acos(d[2] / np.linalg.norm(d))
    phi = math.atan2(d[1], d[0])
    ct = math.cos(beta) * math.cos(theta) + math.sin(beta) * math.cos(phi - alpha) * math.sin(theta)
    re = math.cos(beta) * math.sin(theta) * math.cos(phi - alpha) - math.sin(beta) * math.cos(theta)
    im = math.sin(theta) * math.sin(phi - alpha)
    return math.degrees(math.acos(max(-1.0, min(1.0, ct)))), math.degrees(math.atan2(im, re))


def test_peak_gain_is_krauss_rule() -> None:
    assert SPHERE_SQ_DEG == pytest.approx(41252.96, abs=0.01)
    assert aimed_peak_gain_dbi(60.0) == pytest.approx(G60)
    assert aimed_peak_gain_dbi(60.0) == pytest.approx(10.59, abs=0.01)
    assert aimed_peak_gain_dbi(30.0) - aimed_peak_gain_dbi(60.0) == pytest.approx(20 * math.log10(2))


def test_boresight_and_half_power_points_by_hand() -> None:
    uav = np.array([0.0, 0.0, 40.0])
    aim = np.array([100.0, 0.0, 40.0])  # level boresight along +x
    assert uav_gain_dbi(uav, aim, AIMED, aim) == pytest.approx(G60)
    # the same direction, twice as far: through the pattern (not the on-target shortcut)
    assert uav_gain_dbi(uav, 2 * aim - uav, AIMED, aim) == pytest.approx(G60, abs=1e-9)
    r = 80.0
    for az in (30.0, -30.0):  # horizontal cut, HPBW/2 off: -3 dB
        peer = uav + r * np.array([math.cos(math.radians(az)), math.sin(math.radians(az)), 0.0])
        assert uav_gain_dbi(uav, peer, AIMED, aim) == pytest.approx(G60 - 3.0, abs=1e-9)
    for el in (30.0, -30.0):  # vertical cut
        peer = uav + r * np.array([math.cos(math.radians(el)), 0.0, math.sin(math.radians(el))])
        assert uav_gain_dbi(uav, peer, AIMED, aim) == pytest.approx(G60 - 3.0, abs=1e-9)
    # a 45 deg off-axis cut: A_EV + A_EH = 12 (a^2 + b^2)/HPBW^2 with the LCS angles of the point
    peer = uav + r * np.array([1.0, math.tan(math.radians(20.0)), 0.3])
    t, p = _hand_lcs_angles(uav, aim, peer)
    assert uav_gain_dbi(uav, peer, AIMED, aim) == pytest.approx(G60 + _hand_38901(t, p), abs=1e-9)


def test_side_lobe_floor() -> None:
    uav = np.array([0.0, 0.0, 30.0])
    aim = np.array([50.0, 0.0, 30.0])
    behind = np.array([-50.0, 0.0, 30.0])
    assert uav_gain_dbi(uav, behind, AIMED, aim) == pytest.approx(G60 - 30.0)

    # the floor caps the sum of both cuts: 80 deg azimuth (21.3 dB) and 60 deg elevation (12 dB),
    # each above the floor alone, 33.3 dB together; at 70 deg azimuth 16.3 + 12 = 28.3 dB < 30
    def toward(az: float, el: float) -> np.ndarray:
        a, e = math.radians(az), math.radians(el)
        return uav + np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])

    assert uav_gain_dbi(uav, toward(80.0, 60.0), AIMED, aim) == pytest.approx(G60 - 30.0)
    assert uav_gain_dbi(uav, toward(70.0, 60.0), AIMED, aim) == pytest.approx(
        G60 - 12 * (70 / 60) ** 2 - 12.0
    )
    floor20 = UavConfig(antenna="aimed", aimed_beamwidth_deg=60.0, aimed_side_lobe_db=20.0)
    assert uav_gain_dbi(uav, behind, floor20, aim) == pytest.approx(G60 - 20.0)
    # nowhere below the floor, nowhere above the peak
    rng = np.random.default_rng(4)
    v = rng.standard_normal((20_000, 3))
    g = uav_gain_dbi(uav, uav + v, AIMED, aim)
    assert g.min() >= G60 - 30.0 - 1e-9 and g.max() <= G60 + 1e-12


def test_pointing_follows_the_serving_bs() -> None:
    """Wherever the UAV is, the serving BS is at G_max; an interferer at the pattern's value for
    its off-boresight angles (TR 38.901 rotation computed by hand from the angles)."""
    rng = np.random.default_rng(8)
    serving = np.array([60.0, 80.0, 25.0])
    other = np.array([300.0, 120.0, 25.0])
    for _ in range(200):
        uav = np.array([rng.uniform(0, 400), rng.uniform(0, 400), rng.uniform(10, 50)])
        assert uav_gain_dbi(uav, serving, AIMED, serving) == G60
        t, p = _hand_lcs_angles(uav, serving, other)
        assert uav_gain_dbi(uav, other, AIMED, serving) == pytest.approx(G60 + _hand_38901(t, p), abs=1e-9)
    # a known geometry: UAV level with both BSs, interferer 90 deg off the boresight: -27 dB
    uav = np.array([0.0, 0.0, 25.0])
    g = uav_gain_dbi(uav, np.array([[100.0, 0.0, 25.0], [0.0, 100.0, 25.0], [100.0, 100.0, 25.0]]),
                     AIMED, np.array([100.0, 0.0, 25.0]))  # fmt: skip
    np.testing.assert_allclose(g, [G60, G60 - 27.0, G60 - 6.75], atol=1e-9)  # 12 (90/60)^2, 12 (45/60)^2
    # downtilted boresight (UAV at 50 m, BS at 25 m, 100 m away), interferer to the side, by hand:
    # beta = atan(25/100); u = (0, 100, -25)/|.|; cos theta' = -0.25 cos(beta)/sqrt(1.0625)...
    beta = math.atan2(25.0, 100.0)
    n = math.hypot(100.0, 25.0)
    cos_t = (-25.0 / n) * math.cos(beta)
    phi = math.degrees(math.atan2(100.0 / n, (25.0 / n) * math.sin(beta)))
    hand = G60 + _hand_38901(math.degrees(math.acos(cos_t)), phi)
    uav = np.array([0.0, 0.0, 50.0])
    got = uav_gain_dbi(uav, np.array([0.0, 100.0, 25.0]), AIMED, np.array([100.0, 0.0, 25.0]))
    assert got == pytest.approx(hand, abs=1e-9)
    assert got == pytest.approx(G60 - 25.58, abs=0.01)


def test_gain_depends_on_the_relative_geometry_only() -> None:
    rng = np.random.default_rng(2)
    uav, aim, peer = rng.uniform(0, 100, (3, 3))
    g = uav_gain_dbi(uav, peer, AIMED, aim)
    c, s = math.cos(1.1), math.sin(1.1)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])  # about the vertical, then shifted
    shift = np.array([7.0, -3.0, 2.0])
    g2 = uav_gain_dbi(rot @ uav + shift, rot @ peer + shift, AIMED, rot @ aim + shift)
    assert g2 == pytest.approx(g, abs=1e-9)


@pytest.mark.parametrize("hpbw", [20.0, 45.0, 60.0, 90.0, 110.0])
def test_krauss_peak_keeps_the_pattern_near_lossless(hpbw: float) -> None:
    """Monte Carlo mean of the linear gain over uniform directions: within 1 dB of 0 dBi over the
    configurable beamwidths (Kraus's rule is an approximation; the floor adds side-lobe power)."""
    rng = np.random.default_rng(5)
    v = rng.standard_normal((400_000, 3))
    cfg = UavConfig(antenna="aimed", aimed_beamwidth_deg=hpbw)
    g = uav_gain_dbi(np.zeros(3), v, cfg, np.array([1.0, 0.0, -0.3]))
    assert abs(10 * math.log10(np.mean(10 ** (g / 10)))) < 1.0


def test_aim_none_means_each_peer_is_served() -> None:
    uav = np.array([[10.0, 20.0, 30.0]] * 3)
    peers = np.array([[0.0, 0.0, 25.0], [300.0, 0.0, 25.0], [0.0, 300.0, 25.0]])
    np.testing.assert_array_equal(uav_gain_dbi(uav, peers, AIMED), np.full(3, G60))
    with pytest.raises(InputError, match="coincide"):
        uav_gain_dbi(peers[0], peers[1], AIMED, peers[0])  # UAV on the aim point: no boresight


# -- isotropic and nadir: the values of the starting commit, bit for bit ------------------------
BS = np.array([[60.0, 80.0, 25.0], [300.0, 120.0, 25.0], [200.0, 330.0, 28.0]])
PTS = np.array([[150.0, 150.0, 30.0], [61.0, 95.0, 12.0], [380.0, 20.0, 50.0], [200.0, 329.0, 45.0]])
LOS = np.array([True, False, True])
# rows per point: gains to the 3 BSs, downlink SINR (BS 0 serving), uplink SNR and capacity to
# BS 0; "uav": uav_gain_dbi(PTS[:, None], BS[None]) flattened. Margin 2.5 dB, full load.
BEFORE = {
    "isotropic": [
        [-82.91730830562217, -102.35906333727212, -77.41312671120515, -5.5180669044460835, 53.248454139508326, 19103861.242885496],
        [-80.59777051572767, -101.1222747356081, -73.86432647765831, -6.741602835473543, 55.56799192940282, 19936034.66834183],
        [-133.9811029669403, -96.73914793947368, -107.11270340077337, -37.6233684198876, 2.1846594781901842, 1520666.323035383],
        [-112.34665839825186, -113.90619041776847, -88.70007177601224, -23.65968942881186, 23.819104046878635, 8551991.294506548],
    ],
    "nadir": [
        [-87.10972543745744, -106.7176980425974, -82.10278879354118, -5.021923337249966, 49.056037007673055, 17599767.140297577],
        [-98.81654387818627, -106.81490458832067, -79.62800049185387, -19.196838927230203, 37.34921856694423, 13400000.033651147],
        [-137.6914173823763, -98.82693375527919, -111.04712385347457, -39.11769433384276, -1.525654937245804, 830234.6065139455],
        [-116.15510526081343, -117.47928492265777, -81.56953183580941, -34.58669203702761, 20.01065718431707, 7194654.050490619],
    ],
}  # fmt: skip
BEFORE_NADIR_UAV = [
    -4.192417131835264, -4.35863470532528, -4.689662082336029, -18.218773362458588, -5.692629852712568,
    -5.763674014195563, -3.710314415435982, -2.0877858158055007, -3.934420452701201, -3.8084468625615715,
    -3.5730945048892915, 7.130539940202825,
]  # fmt: skip


@pytest.mark.parametrize("antenna", ["isotropic", "nadir", "directional"])
def test_isotropic_and_nadir_are_unchanged(antenna: str) -> None:
    """'directional' (the old name of the nadir pattern) still reads as 'nadir', with a warning."""
    # the values below were recorded at the then-default 1.08 MHz uplink
    data = {
        "uav": {"antenna": antenna},
        "radio": {"uplink_interference_margin_db": 2.5, "uplink_bandwidth_hz": 1.08e6},
    }
    if antenna == "directional":
        with pytest.warns(DeprecationWarning, match="'nadir'"):
            s = scenario_from_dict(data)
    else:
        with warnings.catch_warnings():
            warnings.simplefilter("error", DeprecationWarning)
            s = scenario_from_dict(data)
    key = "isotropic" if antenna == "isotropic" else "nadir"
    assert s.uav.antenna == key
    par = link_parameters(s, BS[0])  # an aim point changes nothing for these antennas
    for p, row in zip(PTS, BEFORE[key], strict=True):
        g = channel_gains_db(BS, p, LOS, par)
        assert np.array_equal(g, channel_gain_db(BS, np.broadcast_to(p, BS.shape), LOS, s, BS[0]))
        got = [*map(float, g), float(downlink_sinr_db(g[0], g[1:], s)), float(uplink_snr_db(g[0], s)),
               float(uplink_capacity_bps(g[0], s))]  # fmt: skip
        assert got == row
    uav = [float(v) for v in uav_gain_dbi(PTS[:, None, :], BS[None, :, :], s.uav).ravel()]
    assert uav == ([0.0] * 12 if key == "isotropic" else BEFORE_NADIR_UAV)
    if key == "nadir":  # the nadir pattern, by its formula
        _, zen = direction_deg(PTS[0], BS[1])
        hand = nadir_peak_gain_dbi(90.0) - min(12.0 * ((180.0 - float(zen)) / 90.0) ** 2, 30.0)
        assert uav[1] == pytest.approx(hand, abs=1e-12)
