"""Compiled channel gains: the mission's per-step truth (one UAV, every BS) and radio-map tables.

:func:`ecaaf.comm.link.channel_gain_db` is vectorised numpy with input validation: right for
grids of points, but for three links per 0.1 s step its ~60 small array operations cost
~0.2 ms, about 5 % of a mission's wall time. :func:`channel_gains_db` evaluates the same
model link by link -- g = -PL_UMa-AV(state) + G_BS(best sector) + G_UAV -- with the numpy
functions' expressions in their order (TR 36.777 UMa-AV above 22.5 m, TR 38.901 UMa with its
breakpoint below, distances clamped to 10 m; the TR 38.901 element pattern over the sectors and
the downtilted ULA's array factor; the isotropic or downward directional UAV antenna), so the
gains are the same bits (tests/comm/test_link_kernel.py compares them with ``channel_gain_db``).
:func:`gain_tables_db` gives a radio map's LoS and NLoS tables in one pass over its grid (each
point's direction and antenna gains once for both states; ~0.2 s of numpy per BS before).

Inputs it cannot take as they are -- a UAV outside the path-loss model's validity range
(h_UT in [1.5, 300] m, d2D <= 4 km above 22.5 m, 5 km below), a BS level with the UAV at zero
distance, no sector configured -- make it return NaN gains, and the caller falls back to
``channel_gain_db``, which names the problem.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from ecaaf.comm.antenna import ELEMENT_HPBW_DEG, ELEMENT_SLA_DB, directional_peak_gain_dbi
from ecaaf.comm.pathloss import (
    AERIAL_MIN_HEIGHT_M,
    H_UT_RANGE_M,
    SPEED_OF_LIGHT_MPS,
    UMA_H_E_M,
    UMA_MIN_D2D_M,
)
from ecaaf.config import Scenario

FloatArray = NDArray[np.float64]


def link_parameters(scenario: Scenario) -> FloatArray:
    """The model constants :func:`channel_gains_db` takes, packed (validated by the config):
    carrier, BS element gain, elements, downtilt, UAV antenna (0 isotropic, 1 directional),
    its beamwidth and peak gain, then the sector boresights."""
    r, u = scenario.radio, scenario.uav
    directional = u.antenna != "isotropic"
    hpbw = float(u.directional_beamwidth_deg) if directional else 1.0
    peak = directional_peak_gain_dbi(hpbw) if directional else 0.0
    head = [float(r.carrier_ghz), float(r.bs_element_gain_dbi), float(r.bs_elements_vertical),
            float(r.bs_downtilt_deg), float(directional), hpbw, peak]  # fmt: skip
    return np.array(head + [float(b) for b in r.bs_sector_boresights_deg], dtype=np.float64)


@numba.njit(cache=True, inline="always")
def _direction_deg(dx: float, dy: float, dz: float) -> tuple[float, float, float]:
    """(azimuth, zenith, range) of the vector, as ``antenna._direction``."""
    r = math.sqrt((dx * dx + dy * dy) + dz * dz)
    az = np.degrees(math.atan2(dy, dx))
    c = dz / r if r > 0.0 else 0.0  # (r = 0: the caller defers the link)
    zen = np.degrees(math.acos(min(max(c, -1.0), 1.0)))
    return az, zen, r


@numba.njit(cache=True, inline="always")
def _path_losses_db(d2d: float, h: float, fc: float, h_bs: float) -> tuple[float, float]:
    """``pathloss.uma_av_pathloss_db`` of one link, (LoS, NLoS) (inputs inside the validity range)."""
    d = max(d2d, UMA_MIN_D2D_M)
    dh = h_bs - h
    d3d = math.sqrt(d * d + dh * dh)
    lg_d3d, lg_fc = math.log10(d3d), math.log10(fc)
    if h > AERIAL_MIN_HEIGHT_M:
        pl_los = 28.0 + 22.0 * lg_d3d + 20.0 * lg_fc
        pl_nlos = -17.5 + (46.0 - 7.0 * math.log10(h)) * lg_d3d + 20.0 * math.log10(40.0 * np.pi * fc / 3.0)
        return pl_los, pl_nlos
    d_bp = 4.0 * (h_bs - UMA_H_E_M) * (h - UMA_H_E_M) * fc * 1e9 / SPEED_OF_LIGHT_MPS
    if d <= d_bp:
        pl_los = 28.0 + 22.0 * lg_d3d + 20.0 * lg_fc
    else:
        pl_los = 28.0 + 40.0 * lg_d3d + 20.0 * lg_fc - 9.0 * math.log10(d_bp * d_bp + dh * dh)
    return pl_los, max(pl_los, 13.54 + 39.08 * lg_d3d + 20.0 * lg_fc - 0.6 * (h - 1.5))


@numba.njit(cache=True, inline="always")
def _bs_gain_dbi(az: float, zen: float, par: FloatArray) -> float:
    """``antenna._bs_gain`` toward (azimuth, zenith): best sector's element gain + array factor."""
    n_el = int(par[2])
    theta = np.radians(zen)
    psi = np.pi * (math.cos(theta) - math.cos(np.radians(90.0 + par[3])))
    half = psi / 2.0
    s = math.sin(half)
    if abs(s) < 1e-9:
        ratio = float(n_el * n_el)
    else:
        sn = math.sin(n_el * half)
        ratio = sn * sn / (s * s)
    af = 10.0 * math.log10(max(ratio / n_el, 1e-30))
    v = (zen - 90.0) / ELEMENT_HPBW_DEG
    a_v = -min(12.0 * (v * v), ELEMENT_SLA_DB)
    best = math.inf
    for k in range(7, par.shape[0]):
        w = (az - par[k] + 180.0) % 360.0 - 180.0
        hh = w / ELEMENT_HPBW_DEG
        a_h = -min(12.0 * (hh * hh), ELEMENT_SLA_DB)
        best = min(best, min(-(a_v + a_h), ELEMENT_SLA_DB))
    return (par[1] - best) + af


@numba.njit(cache=True, inline="always")
def _gain_pair_db(
    bx: float, by: float, bz: float, x: float, y: float, h: float, par: FloatArray
) -> tuple[float, float]:
    """(LoS, NLoS) channel gain (dB) of the link BS (bx, by, bz) -> UAV (x, y, h); NaN for a
    link the kernel does not take (see the module docstring)."""
    if not (H_UT_RANGE_M[0] <= h <= H_UT_RANGE_M[1]) or par.shape[0] <= 7:
        return math.nan, math.nan
    dx, dy = x - bx, y - by
    d2d = math.hypot(dx, dy)
    if d2d > (4000.0 if h > AERIAL_MIN_HEIGHT_M else 5000.0) or not math.isfinite(d2d):
        return math.nan, math.nan
    dz = h - bz
    az, zen, r = _direction_deg(dx, dy, dz)
    if not r > 0.0:
        return math.nan, math.nan
    g_bs = _bs_gain_dbi(az, zen, par)
    g_uav = 0.0
    if par[4] != 0.0:  # directional UAV antenna: the zenith of the BS seen from the UAV
        _, zen_u, _ = _direction_deg(-dx, -dy, -dz)
        off = (180.0 - zen_u) / par[5]
        g_uav = par[6] + -min(12.0 * (off * off), ELEMENT_SLA_DB)
    pl_los, pl_nlos = _path_losses_db(d2d, h, par[0], bz)
    return (-pl_los + g_bs) + g_uav, (-pl_nlos + g_bs) + g_uav


@numba.njit(cache=True)
def channel_gains_db(
    bs_xyz: FloatArray, uav: FloatArray, los: NDArray[np.bool_], par: FloatArray
) -> FloatArray:
    """Channel gain (dB) from each BS (n, 3) to the UAV (3,), LoS state per link; NaN where the
    caller must use ``channel_gain_db`` instead (see the module docstring)."""
    n = bs_xyz.shape[0]
    out = np.empty(n)
    for b in range(n):
        g_los, g_nlos = _gain_pair_db(bs_xyz[b, 0], bs_xyz[b, 1], bs_xyz[b, 2], uav[0], uav[1], uav[2], par)
        out[b] = g_los if los[b] else g_nlos
    return out


@numba.njit(cache=True, parallel=True)
def gain_tables_db(bs: FloatArray, pts: FloatArray, par: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(LoS, NLoS) channel gains (dB) from one BS (3,) to points (n, 3): a radio map's gain
    tables, each point's direction and antenna gains computed once for both states."""
    n = pts.shape[0]
    g_los, g_nlos = np.empty(n), np.empty(n)
    for k in numba.prange(n):
        g_los[k], g_nlos[k] = _gain_pair_db(bs[0], bs[1], bs[2], pts[k, 0], pts[k, 1], pts[k, 2], par)
    return g_los, g_nlos


def gains_or_none(bs_xyz: FloatArray, uav: FloatArray, los: NDArray[np.bool_], par: FloatArray) -> Any:
    """:func:`channel_gains_db`, or None when any link needs the validating numpy path."""
    g = channel_gains_db(bs_xyz, uav, los, par)
    return None if np.isnan(g).any() else g
