"""Path loss and LoS probability: 3GPP TR 36.777 UMa-AV, TR 38.901 UMa, Al-Hourani, free space.

All functions are vectorised with numpy broadcasting. Distances in metres, carrier in GHz,
losses in dB. Conventions:

* ``d2d_m`` is the horizontal BS-UE distance, ``h_ut_m`` the UE (UAV) height above ground,
  ``h_bs_m`` the BS antenna height; d3D = sqrt(d2D^2 + (h_BS - h_UT)^2).
* **Validity ranges (enforced, InputError):** 1.5 m <= h_UT <= 300 m (TR 36.777 Table B-2);
  d2D <= 5 km for h_UT <= 22.5 m (TR 38.901 Table 7.4.1-1) and <= 4 km above (TR 36.777);
  0.5 GHz <= fc <= 6 GHz (sub-6 GHz LTE/NR bands of TR 36.777); 1 m < h_BS <= 150 m.
* **Documented clamping:** TR 38.901 UMa is defined for d2D >= 10 m. A UAV may hover next to
  the BS mast, so the path-loss formulas are evaluated at max(d2D, 10 m) for *every* height
  (this also keeps the UMa-AV log terms finite when the UAV is level with the BS antenna).
  The LoS probabilities need no clamp (they equal 1 near the BS).
* **Branch switch at h_UT = 22.5 m (from the standards, kept as is):** LoS path loss is
  continuous there, NLoS jumps up by about 8 dB (d2D = 200 m at 2 GHz: 96.9 dB from TR 38.901
  at 22.5 m, 105.0 dB from TR 36.777 at 22.6 m), so NLoS links just below 22.5 m look better
  than just above. The radio map and planner inherit this; it is not smoothed here.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ecaaf.comm._checks import bool_array, finite_array
from ecaaf.errors import InputError

SPEED_OF_LIGHT_MPS = 299_792_458.0
#: Above this UE height the aerial (UMa-AV) formulas apply, TR 36.777 Annex B.
AERIAL_MIN_HEIGHT_M = 22.5
H_UT_RANGE_M = (1.5, 300.0)
CARRIER_RANGE_GHZ = (0.5, 6.0)
#: UMa effective environment height for the breakpoint distance, TR 38.901 Table 7.4.1-1
#: note 1 (its stochastic h_E = 1 m with probability 1/(1 + C); we use the deterministic 1 m).
UMA_H_E_M = 1.0
UMA_MIN_D2D_M = 10.0

#: Al-Hourani et al., IEEE WCL 2014 (a, b) and GLOBECOM 2014 (eta_LoS, eta_NLoS in dB at 2 GHz),
#: fitted to ITU-R P.1410 statistics. Keys match ``ecaaf.config.Environment``.
AL_HOURANI_PARAMETERS: dict[str, tuple[float, float, float, float]] = {
    "suburban": (4.88, 0.43, 0.1, 21.0),
    "urban": (9.61, 0.16, 1.0, 20.0),
    "dense_urban": (12.08, 0.11, 1.6, 23.0),
    "high_rise_urban": (27.23, 0.08, 2.3, 34.0),
}


def _carrier(carrier_ghz: Any) -> NDArray[np.float64]:
    return finite_array(carrier_ghz, "carrier_ghz", *CARRIER_RANGE_GHZ)


def _d2d_h(d2d_m: Any, h_ut_m: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    h = finite_array(h_ut_m, "h_ut_m", *H_UT_RANGE_M)
    d = finite_array(d2d_m, "d2d_m", 0.0, 5000.0)
    d, h = np.broadcast_arrays(d, h)
    aerial = h > AERIAL_MIN_HEIGHT_M
    if np.any(aerial & (d > 4000.0)):
        raise InputError(
            f"d2d_m = {d[aerial].max():g} is out of range for h_ut_m > 22.5 m (TR 36.777 UMa-AV); allowed: [0, 4000]"
        )
    return d, h


def fspl_db(d3d_m: Any, carrier_ghz: Any) -> NDArray[np.float64]:
    """Free-space path loss FSPL = 20 log10(4 pi d f / c), dB (Friis; ITU-R P.525 eq. 4).

    With d in m and f in GHz this is 20 log10 d + 20 log10 f + 32.45 dB.
    """
    d = finite_array(d3d_m, "d3d_m", 1e-3, 1e7)
    f_hz = _carrier(carrier_ghz) * 1e9
    return np.asarray(20.0 * np.log10(4.0 * np.pi * d * f_hz / SPEED_OF_LIGHT_MPS))


def uma_los_probability(d2d_m: Any, h_ut_m: Any) -> NDArray[np.float64]:
    """TR 38.901 UMa LoS probability (Table 7.4.2-1), valid for h_UT <= 23 m.

    P = 1 for d2D <= 18 m, else [18/d2D + exp(-d2D/63)(1 - 18/d2D)]
    * [1 + C'(h_UT) 5/4 (d2D/100)^3 exp(-d2D/150)], C' = 0 for h_UT <= 13 m,
    C' = ((h_UT - 13)/10)^1.5 for 13 m < h_UT <= 23 m.
    """
    d = finite_array(d2d_m, "d2d_m", 0.0, 5000.0)
    h = finite_array(h_ut_m, "h_ut_m", 1.5, 23.0)
    d, h = np.broadcast_arrays(d, h)
    ds = np.maximum(d, 18.0)  # the d <= 18 m branch is replaced below; avoids 0-division
    c_prime = np.where(h <= 13.0, 0.0, ((np.maximum(h, 13.0) - 13.0) / 10.0) ** 1.5)
    base = 18.0 / ds + np.exp(-ds / 63.0) * (1.0 - 18.0 / ds)
    p = base * (1.0 + c_prime * 1.25 * (ds / 100.0) ** 3 * np.exp(-ds / 150.0))
    return np.asarray(np.where(d <= 18.0, 1.0, p))


def uma_av_los_probability(d2d_m: Any, h_ut_m: Any) -> NDArray[np.float64]:
    """TR 36.777 UMa-AV LoS probability (Table B-1).

    * h_UT <= 22.5 m: TR 38.901 UMa (:func:`uma_los_probability`).
    * 22.5 m < h_UT <= 100 m: P = 1 if d2D <= d1, else d1/d2D + exp(-d2D/p1)(1 - d1/d2D),
      p1 = 4300 log10(h_UT) - 3800, d1 = max(460 log10(h_UT) - 700, 18) m.
    * 100 m < h_UT <= 300 m: P = 1.
    """
    d, h = _d2d_h(d2d_m, h_ut_m)
    low = h <= AERIAL_MIN_HEIGHT_M
    out = np.ones(d.shape, dtype=np.float64)
    if np.any(low):
        out[low] = uma_los_probability(d[low], h[low])
    mid = (~low) & (h <= 100.0)
    if np.any(mid):
        hm, dm = h[mid], d[mid]
        p1 = 4300.0 * np.log10(hm) - 3800.0
        d1 = np.maximum(460.0 * np.log10(hm) - 700.0, 18.0)
        ds = np.maximum(dm, d1)
        p = d1 / ds + np.exp(-ds / p1) * (1.0 - d1 / ds)
        out[mid] = np.where(dm <= d1, 1.0, p)
    return out


def _uma_terrestrial_db(
    d2d: NDArray[np.float64], h_ut: NDArray[np.float64], los: NDArray[np.bool_], fc: Any, h_bs: Any
) -> NDArray[np.float64]:
    """TR 38.901 Table 7.4.1-1 UMa, h_E = 1 m; NLoS = max(PL_LoS, PL'_NLoS)."""
    d3d = np.sqrt(d2d**2 + (h_bs - h_ut) ** 2)
    d_bp = 4.0 * (h_bs - UMA_H_E_M) * (h_ut - UMA_H_E_M) * fc * 1e9 / SPEED_OF_LIGHT_MPS
    pl1 = 28.0 + 22.0 * np.log10(d3d) + 20.0 * np.log10(fc)
    pl2 = 28.0 + 40.0 * np.log10(d3d) + 20.0 * np.log10(fc) - 9.0 * np.log10(d_bp**2 + (h_bs - h_ut) ** 2)
    pl_los = np.where(d2d <= d_bp, pl1, pl2)
    pl_nlos_prime = 13.54 + 39.08 * np.log10(d3d) + 20.0 * np.log10(fc) - 0.6 * (h_ut - 1.5)
    return np.asarray(np.where(los, pl_los, np.maximum(pl_los, pl_nlos_prime)))


def uma_av_pathloss_db(
    d2d_m: Any, h_ut_m: Any, los: Any, carrier_ghz: Any = 2.0, h_bs_m: Any = 25.0
) -> NDArray[np.float64]:
    """TR 36.777 UMa-AV path loss (Table B-2), dB, without shadow fading.

    * 22.5 m < h_UT <= 300 m, d2D <= 4 km:
      LoS  PL = 28.0 + 22 log10(d3D) + 20 log10(fc);
      NLoS PL = -17.5 + (46 - 7 log10(h_UT)) log10(d3D) + 20 log10(40 pi fc / 3).
    * 1.5 m <= h_UT <= 22.5 m: TR 38.901 UMa (Table 7.4.1-1) with breakpoint
      d'_BP = 4 h'_BS h'_UT fc / c, h' = h - h_E, h_E = 1 m; LoS PL1 (d2D <= d'_BP) or
      PL2 = 28 + 40 log10 d3D + 20 log10 fc - 9 log10(d'_BP^2 + (h_BS - h_UT)^2);
      NLoS = max(PL_LoS, 13.54 + 39.08 log10 d3D + 20 log10 fc - 0.6 (h_UT - 1.5)).

    ``los`` is a boolean array (True = LoS) broadcast against the distances. d2D < 10 m is
    evaluated at 10 m (see the module docstring).
    """
    d, h = _d2d_h(d2d_m, h_ut_m)
    los_b = bool_array(los, "los")
    fc = _carrier(carrier_ghz)
    h_bs = finite_array(h_bs_m, "h_bs_m", 1.0 + 1e-9, 150.0)
    d, h, los_b, fc, h_bs = np.broadcast_arrays(d, h, los_b, fc, h_bs)
    d = np.maximum(d, UMA_MIN_D2D_M)
    d3d = np.sqrt(d**2 + (h_bs - h) ** 2)
    pl_los = 28.0 + 22.0 * np.log10(d3d) + 20.0 * np.log10(fc)
    pl_nlos = -17.5 + (46.0 - 7.0 * np.log10(h)) * np.log10(d3d) + 20.0 * np.log10(40.0 * np.pi * fc / 3.0)
    out = np.where(los_b, pl_los, pl_nlos)
    low = h <= AERIAL_MIN_HEIGHT_M
    if np.any(low):
        out[low] = _uma_terrestrial_db(d[low], h[low], los_b[low], fc[low], h_bs[low])
    return np.asarray(out)


def uma_av_shadow_sigma_db(h_ut_m: Any, los: Any) -> NDArray[np.float64]:
    """Shadow-fading standard deviation, dB (TR 36.777 Table B-2; TR 38.901 Table 7.4.1-1).

    h_UT > 22.5 m: LoS 4.64 exp(-0.0066 h_UT), NLoS 6. h_UT <= 22.5 m (UMa): LoS 4, NLoS 6.
    """
    h = finite_array(h_ut_m, "h_ut_m", *H_UT_RANGE_M)
    los_b = bool_array(los, "los")
    h, los_b = np.broadcast_arrays(h, los_b)
    sigma_los = np.where(h > AERIAL_MIN_HEIGHT_M, 4.64 * np.exp(-0.0066 * h), 4.0)
    return np.asarray(np.where(los_b, sigma_los, 6.0))


def draw_shadow_fading_db(h_ut_m: Any, los: Any, rng: np.random.Generator) -> NDArray[np.float64]:
    """One zero-mean log-normal shadow-fading draw per element, dB (sigma from the table above)."""
    sigma = uma_av_shadow_sigma_db(h_ut_m, los)
    return np.asarray(rng.normal(0.0, 1.0, size=sigma.shape) * sigma)


def _environment(environment: str) -> tuple[float, float, float, float]:
    try:
        return AL_HOURANI_PARAMETERS[environment]
    except (KeyError, TypeError):
        allowed = ", ".join(repr(k) for k in AL_HOURANI_PARAMETERS)
        raise InputError(f"environment {environment!r} is unknown; allowed: {allowed}") from None


def al_hourani_los_probability(elevation_deg: Any, environment: str) -> NDArray[np.float64]:
    """Al-Hourani (IEEE WCL 2014, eq. 5) LoS probability, fitted to ITU-R P.1410.

    P_LoS(theta) = 1 / (1 + a exp(-b (theta - a))), theta = elevation angle in **degrees**
    (0..90), a, b per environment (:data:`AL_HOURANI_PARAMETERS`).
    """
    a, b, _, _ = _environment(environment)
    theta = finite_array(elevation_deg, "elevation_deg", 0.0, 90.0)
    return np.asarray(1.0 / (1.0 + a * np.exp(-b * (theta - a))))


def al_hourani_mean_pathloss_db(
    d3d_m: Any, elevation_deg: Any, environment: str, carrier_ghz: Any = 2.0
) -> NDArray[np.float64]:
    """Mean air-to-ground path loss, dB (Al-Hourani et al., GLOBECOM 2014, eq. 6 averaged).

    PL = FSPL(d3D, fc) + P_LoS eta_LoS + (1 - P_LoS) eta_NLoS, eta = mean excess loss in dB.
    """
    _, _, eta_los, eta_nlos = _environment(environment)
    p = al_hourani_los_probability(elevation_deg, environment)
    return np.asarray(fspl_db(d3d_m, carrier_ghz) + p * eta_los + (1.0 - p) * eta_nlos)


def al_hourani_excess_db(environment: str) -> tuple[float, float]:
    """(eta_LoS, eta_NLoS), dB, of an environment."""
    _, _, eta_los, eta_nlos = _environment(environment)
    return eta_los, eta_nlos
