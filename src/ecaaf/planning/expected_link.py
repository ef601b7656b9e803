"""The explorer's per-state speed model: the speed limit the offloading model predicts at a point
when the serving link is LoS and when it is NLoS, with the downlink SINR against the *expected*
interference of the other base stations.

The UAV knows the base stations' sites (it is served by one of them) but not the city, so it
does not know whether an interferer's ray is clear. With ``P_i`` the probability that BS i's
ray is LoS (the probabilistic radio map) and ``g_i,LoS``, ``g_i,NLoS`` its channel gains in
each state (the link model: path loss, BS array, the UAV antenna aimed at the serving BS), the
expected interference power is

    E[I] = load * P_tx * sum_i (P_i 10^(g_i,LoS / 10) + (1 - P_i) 10^(g_i,NLoS / 10))

and the serving link's SINR in state s is ``SINR_s = P_tx + g_s - 10 log10(E[I] + N)`` (the SINR
at the mean interference, a mean-field approximation: the speed is not linear in the SINR, so
it is not the expected speed over the interferers' states). The state's speed limit is the
offloading model's at the state's uplink capacity and that SINR (the fading of a feature
message: Rician in LoS, Rayleigh in NLoS): ``v_s = speed(C_s, SINR_s, los = s)``. Without
interference prediction, ``v_s = speed(C_s)`` (no downlink loss predicted, as ECAAF).

The offloading model is evaluated once per mission on a (capacity, SINR) grid and read
bilinearly (its delivery statistics cost ~2 us per point, the field asks for 50 k points every
few seconds); the link tables are read trilinearly on the probabilistic map's grid.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numba
import numpy as np

from ecaaf.errors import InputError
from ecaaf.planning.belief import FloatArray

__all__ = ["CAPACITY_STEP_BPS", "SINR_STEP_DB", "ExpectedLinkSpeeds", "SpeedTable", "trilinear"]

#: Steps of the speed table: 0.25 Mbit/s of uplink capacity (1/8 m/s of speed at 2 Mbit per
#: metre) and 0.5 dB of SINR (the delivery probability moves by < 5 % per 0.5 dB).
CAPACITY_STEP_BPS = 0.25e6
SINR_STEP_DB = 0.5
#: SINR span of the speed table, dB: below it a feature message is never delivered, above it
#: always at the first attempt (beyond the table the edge values hold).
SINR_RANGE_DB = (-30.0, 50.0)
#: Queries of at least this many points keep their static table values for the next query.
STATIC_MEMO_MIN_POINTS = 1024


@numba.njit(cache=True)
def _trilinear_many(
    x: FloatArray, y: FloatArray, z: FloatArray, tables: FloatArray, p: FloatArray, out: FloatArray
) -> None:
    axes = (x, y, z)
    for n in range(p.shape[0]):
        idx = np.empty(3, np.int64)
        frac = np.empty(3)
        for k in range(3):
            ax = axes[k]
            v = min(max(p[n, k], ax[0]), ax[-1])
            i = np.searchsorted(ax, v, side="right") - 1
            i = min(max(i, 0), ax.size - 2)
            idx[k] = i
            frac[k] = (v - ax[i]) / (ax[i + 1] - ax[i])
        i, j, l = idx[0], idx[1], idx[2]
        fx, fy, fz = frac[0], frac[1], frac[2]
        for t in range(tables.shape[0]):
            acc = 0.0
            for dx in range(2):
                wx = fx if dx else 1.0 - fx
                for dy in range(2):
                    wy = fy if dy else 1.0 - fy
                    for dz in range(2):
                        wz = fz if dz else 1.0 - fz
                        acc += wx * wy * wz * tables[t, i + dx, j + dy, l + dz]
            out[t, n] = acc


def trilinear(
    x_m: FloatArray, y_m: FloatArray, z_m: FloatArray, tables: FloatArray, xyz_m: FloatArray
) -> FloatArray:
    """Trilinear interpolation of ``tables`` (k, nx, ny, nz) on the axes at points (n, 3),
    clamped into the grid: (k, n). Compiled."""
    p = np.ascontiguousarray(np.asarray(xyz_m, dtype=np.float64).reshape(-1, 3))
    t = np.ascontiguousarray(tables, dtype=np.float64)
    if t.ndim != 4 or t.shape[1:] != (x_m.size, y_m.size, z_m.size):
        raise InputError(f"tables must be (k, {x_m.size}, {y_m.size}, {z_m.size}), got {t.shape}")
    if not np.all(np.isfinite(p)):
        raise InputError("interpolation points contain NaN or infinity")
    out = np.empty((t.shape[0], p.shape[0]))
    _trilinear_many(
        np.ascontiguousarray(x_m, dtype=np.float64),
        np.ascontiguousarray(y_m, dtype=np.float64),
        np.ascontiguousarray(z_m, dtype=np.float64),
        t,
        p,
        out,
    )
    return out


def _state_speed(
    speed_model: Callable[..., FloatArray], los: bool
) -> Callable[[FloatArray, FloatArray], FloatArray]:
    """``speed(C, SINR)`` of one link state (the fading of its feature messages)."""

    def speed(c: FloatArray, sinr: FloatArray) -> FloatArray:
        return speed_model(c, sinr, downlink_los=np.full(np.shape(c), los))

    return speed


class SpeedTable:
    """``speed(C, SINR)`` of one link state on a regular grid, read bilinearly (clamped)."""

    def __init__(
        self, speed: Callable[[FloatArray, FloatArray], FloatArray], capacity_max_bps: float
    ) -> None:
        if not (np.isfinite(capacity_max_bps) and capacity_max_bps > 0):
            raise InputError(f"speed table needs a positive capacity span (got {capacity_max_bps})")
        n_c = int(np.ceil(capacity_max_bps / CAPACITY_STEP_BPS)) + 1
        self.capacity_bps = np.arange(n_c) * CAPACITY_STEP_BPS
        lo, hi = SINR_RANGE_DB
        self.sinr_db = lo + np.arange(round((hi - lo) / SINR_STEP_DB) + 1) * SINR_STEP_DB
        c, s = np.meshgrid(self.capacity_bps, self.sinr_db, indexing="ij")
        self.speed_mps = np.asarray(speed(c.ravel(), s.ravel()), dtype=np.float64).reshape(c.shape)
        if not np.all(np.isfinite(self.speed_mps)) or np.any(self.speed_mps <= 0):
            raise InputError("the speed model must give positive finite speeds")

    def __call__(self, capacity_bps: FloatArray, sinr_db: FloatArray) -> FloatArray:
        out = []
        for ax, v in ((self.capacity_bps, capacity_bps), (self.sinr_db, sinr_db)):
            u = (np.clip(np.asarray(v, dtype=np.float64), ax[0], ax[-1]) - ax[0]) / (ax[1] - ax[0])
            i = np.minimum(u.astype(np.intp), ax.size - 2)
            out.append((i, u - i))
        (i, fi), (j, fj) = out
        t = self.speed_mps
        return np.asarray(
            (1 - fi) * ((1 - fj) * t[i, j] + fj * t[i, j + 1])
            + fi * ((1 - fj) * t[i + 1, j] + fj * t[i + 1, j + 1]),
            dtype=np.float64,
        )


class ExpectedLinkSpeeds:
    """Per-state speed limits (module docstring) on the grid ``x_m, y_m, z_m``.

    Args:
        axes: the grid's (x_m, y_m, z_m).
        serving: the serving BS's index into the gain tables.
        capacity_tables_bps: (LoS, NLoS) uplink capacities of the serving link, (nx, ny, nz).
        gain_tables_db: (LoS, NLoS) channel gains of every BS, (n_bs, nx, ny, nz) each (only
            the interferers' and the serving BS's are read).
        speed_model: ``(uplink_bps, downlink_sinr_db | None, downlink_los=) -> m/s``, the
            offloading model's prediction.
        sinr_model: ``(gain_serving_db, gain_interferers_db (n_int, ...)) -> dB``.
        interference: predict the downlink SINR (else no downlink loss is predicted).
    """

    def __init__(
        self,
        axes: Sequence[FloatArray],
        serving: int,
        capacity_tables_bps: tuple[FloatArray, FloatArray],
        gain_tables_db: tuple[FloatArray, FloatArray],
        speed_model: Callable[..., FloatArray],
        sinr_model: Callable[[FloatArray, FloatArray], FloatArray],
        interference: bool = True,
    ) -> None:
        self.x_m, self.y_m, self.z_m = (np.asarray(a, dtype=np.float64) for a in axes)
        self.serving = int(serving)
        c_los, c_nlos = (np.asarray(t, dtype=np.float64) for t in capacity_tables_bps)
        g_los, g_nlos = (np.asarray(t, dtype=np.float64) for t in gain_tables_db)
        grid = (self.x_m.size, self.y_m.size, self.z_m.size)
        if g_los.shape != g_nlos.shape or g_los.shape[1:] != grid or not 0 <= self.serving < g_los.shape[0]:
            raise InputError("gain tables must be (n_bs, nx, ny, nz) with the serving BS among them")
        if c_los.shape != grid or c_nlos.shape != grid:
            raise InputError(f"capacity tables must be {grid}")
        self.others = tuple(b for b in range(g_los.shape[0]) if b != self.serving)
        self.interference = bool(interference) and bool(self.others)
        self.sinr_model = sinr_model
        self.speed_model = speed_model
        # One stack read in one pass: capacities (LoS, NLoS), then gains (LoS, NLoS) of the
        # serving BS and of each interferer.
        stack = [c_los, c_nlos]
        if self.interference:
            for b in (self.serving, *self.others):
                stack += [g_los[b], g_nlos[b]]
        self._tables = np.ascontiguousarray(np.stack(stack))
        self._static: tuple[FloatArray, FloatArray] | None = None  # (points, values) of the last large query
        c_max = float(max(np.nanmax(c_los), np.nanmax(c_nlos)))
        self.tables = (
            (
                SpeedTable(_state_speed(speed_model, True), c_max),
                SpeedTable(_state_speed(speed_model, False), c_max),
            )
            if self.interference
            else None
        )

    def _static_values(self, flat: FloatArray) -> FloatArray:
        """The static tables at points (n, 3); a large query's values are kept (the field asks
        at the same cell centres every time)."""
        memo = self._static
        if memo is not None and memo[0].shape == flat.shape and np.array_equal(memo[0], flat):
            return memo[1]
        vals = trilinear(self.x_m, self.y_m, self.z_m, self._tables, flat)
        if flat.shape[0] >= STATIC_MEMO_MIN_POINTS:
            self._static = (flat.copy(), vals)
        return vals

    def state_speeds_mps(
        self, xyz_m: FloatArray, p_los_others: FloatArray | None = None
    ) -> tuple[FloatArray, FloatArray]:
        """(v_LoS, v_NLoS) at points (..., 3); ``p_los_others`` (n_others, ...): the
        interferers' P(LoS) there, in the order of :attr:`others` (needed with interference)."""
        p = np.asarray(xyz_m, dtype=np.float64)
        shape = p.shape[:-1]
        vals = self._static_values(p.reshape(-1, 3))
        c_los, c_nlos = vals[0], vals[1]
        if self.tables is None:
            return (
                np.asarray(self.speed_model(c_los, None), dtype=np.float64).reshape(shape),
                np.asarray(self.speed_model(c_nlos, None), dtype=np.float64).reshape(shape),
            )
        if p_los_others is None:
            raise InputError("interference prediction needs the interferers' P(LoS)")
        prob = np.asarray(p_los_others, dtype=np.float64).reshape(len(self.others), -1)
        g_int = np.empty((len(self.others), vals.shape[1]))
        for k in range(len(self.others)):
            gl, gn = vals[4 + 2 * k], vals[5 + 2 * k]
            top = np.maximum(gl, gn)  # log-sum-exp form: no underflow at -150 dB
            g_int[k] = top + 10.0 * np.log10(
                prob[k] * 10.0 ** ((gl - top) / 10.0) + (1.0 - prob[k]) * 10.0 ** ((gn - top) / 10.0)
            )
        sinr_los = self.sinr_model(vals[2], g_int)
        sinr_nlos = self.sinr_model(vals[3], g_int)
        t_los, t_nlos = self.tables
        return t_los(c_los, sinr_los).reshape(shape), t_nlos(c_nlos, sinr_nlos).reshape(shape)
