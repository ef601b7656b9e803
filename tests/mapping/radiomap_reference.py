"""The former NumPy radio-map queries, kept as the reference the compiled kernels must equal."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ecaaf.geometry.los import NLOS
from ecaaf.mapping.radiomap import RadioMap


def trilinear(rm: RadioMap, table: NDArray[np.float32], p: NDArray[np.float64]) -> NDArray[np.float64]:
    idx, w = [], []
    for axis, v in zip((rm.x_m, rm.y_m, rm.z_m), (p[..., 0], p[..., 1], p[..., 2]), strict=True):
        i = np.clip(np.searchsorted(axis, v, side="right") - 1, 0, axis.size - 2)
        idx.append(i)
        w.append((v - axis[i]) / (axis[i + 1] - axis[i]))
    out = np.zeros(p.shape[:-1])
    for dx in (0, 1):
        for dy in (0, 1):
            for dz in (0, 1):
                wt = (w[0] if dx else 1 - w[0]) * (w[1] if dy else 1 - w[1]) * (w[2] if dz else 1 - w[2])
                out = out + wt * table[idx[0] + dx, idx[1] + dy, idx[2] + dz]
    return out


def select(rm: RadioMap, b: int, p: NDArray[np.float64], state: NDArray[np.int8]) -> tuple[NDArray, NDArray]:
    nlos = state == NLOS
    gain = np.where(nlos, trilinear(rm, rm.gain_nlos_db[b], p), trilinear(rm, rm.gain_los_db[b], p))
    cap = np.where(nlos, trilinear(rm, rm.capacity_nlos_bps[b], p), trilinear(rm, rm.capacity_los_bps[b], p))
    return gain, cap


def nearest_state(rm: RadioMap, b: int, p: NDArray[np.float64]) -> NDArray[np.int8]:
    idx = []
    for axis, v in zip((rm.x_m, rm.y_m, rm.z_m), (p[..., 0], p[..., 1], p[..., 2]), strict=True):
        step = axis[1] - axis[0] if axis.size > 1 else 1.0
        idx.append(np.clip(np.rint((v - axis[0]) / step).astype(np.intp), 0, axis.size - 1))
    return rm.state[b][idx[0], idx[1], idx[2]]
