"""The radio map's grid axes and the BS-centred (azimuth, elevation) CSI direction bins."""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray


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
