"""The radio map's grid axes and the BS-centred (azimuth, elevation) CSI direction bins."""

from __future__ import annotations

import math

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
    """Flat (azimuth, elevation) bin of each point seen from the BS: ia * n_el + ie."""
    d = np.asarray(xyz, dtype=np.float64) - bs_xyz
    az = np.degrees(np.arctan2(d[..., 1], d[..., 0])) % 360.0
    el = np.degrees(np.arctan2(d[..., 2], np.hypot(d[..., 0], d[..., 1])))
    n_az, n_el = math.ceil(360.0 / az_bin_deg), math.ceil(180.0 / el_bin_deg)
    ia = np.minimum(np.floor(az / az_bin_deg), n_az - 1).astype(np.int32)
    ie = np.minimum(np.floor((el + 90.0) / el_bin_deg), n_el - 1).astype(np.int32)
    return (ia * n_el + ie).astype(np.int32)
