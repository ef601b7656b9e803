"""A speed belief learnt from the map-update rate the UAV actually got (paper Sec. IV-B, V-B).

The offloading model predicts the speed limit from a predicted uplink capacity
(:func:`ecaaf.offload.model.predicted_speed_limit_mps`); a UAV that does not know the other
base stations cannot predict the downlink losses that send it to onboard processing, so in
NLoS that prediction is optimistic. This belief corrects it with what the UAV measures: the
speed limit in force at each step, ``v = min(v_max, update_rate / frames_per_m)``.

**Model.** Work in slowness ``w = 1 / v`` (s/m): expected time is the integral of expected
slowness, so the speed that gives the expected time is ``1 / E[w]``, the harmonic mean. Per
link state s (LoS, NLoS), altitude band a and horizontal-distance band d (to the serving BS)
the belief learns a multiplicative correction of the model's slowness ``w_s(x) = 1 / v_s(x)``
(``v_s``: the model's limit at x in state s, passed in as ``model_speeds``): each observation
gives ``q = w_measured / w_s(x)``, weighted by its duration ``dt`` times the state's label
weight (``p_los`` for LoS, ``1 - p_los`` for NLoS; 0/1 for a hard label). The correction is a
two-level shrinkage mean (the posterior mean of a Gaussian hierarchy with known variance ratios):

    r_s   = (tau_state * 1   + sum_s dt q) / (tau_state + sum_s dt)            per state
    r_sad = (tau_bin   * r_s + sum_sad dt q) / (tau_bin + sum_sad dt)          per state and band

so with no data r = 1 and the belief *is* the offloading model; a band with no data takes its
state's pooled correction (the downlink bottleneck is a property of NLoS, wherever it is
met); with data the band's own mean takes over. At a point x with LoS probability P:

    w_s(x)  = max(r_sad / v_s(x), 1 / v_max)                  never faster than the UAV can fly
    E[w](x) = P w_LoS(x) + (1 - P) w_NLoS(x),   expected speed limit = 1 / E[w](x)

**At the current position the measured limit rules:** given it, points within ``current_radius_m``
of the UAV get ``1 / v_measured``, blended linearly into ``E[w]`` out to twice that radius.

**Defaults and their reasons.** ``tau_state = tau_bin = 10 s``: consecutive 0.1 s steps are not
independent; the link decorrelates over the shadow-fading correlation distance of TR 38.901
UMa (Table 7.5-6: 37 m LoS, 50 m NLoS), 7-10 s of flight at a typical 5 m/s, so the prior
counts as one independent observation at each level. Altitude edges ``22.5, 30, 40 m``: 22.5 m
is TR 36.777's switch from the terrestrial (TR 38.901 UMa) to the aerial path-loss model; above
the 25 m BS two 10 m bands cover its array's side lobes (gains swing by 10 dB within 10 m
there). Distance edges ``50, 100, 200 m``: doubling distances, one band per 6 dB of free-space
loss. ``current_radius_m = 5 m``: the radio map's vertical step, within which its prediction
cannot resolve a change.

Deterministic: no randomness; the same calls give the same numbers.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from ecaaf.errors import InputError

FloatArray = NDArray[np.float64]
#: xyz (..., 3) -> (v_LoS, v_NLoS) (...,), m/s: the offloading model's limits in each state.
StateSpeeds = Callable[[FloatArray], tuple[FloatArray, FloatArray]]

#: State indices of the belief's tables.
LOS_STATE = 0
NLOS_STATE = 1


def _edges(name: str, edges: Sequence[float]) -> FloatArray:
    e = np.asarray(edges, dtype=np.float64).ravel()
    if not np.all(np.isfinite(e)) or np.any(np.diff(e) <= 0):
        raise InputError(f"{name} must be finite and strictly increasing (got {list(edges)})")
    return e


def _positive(name: str, value: float) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise InputError(f"{name} must be a positive finite number (got {value})")
    return v


class LearnedSpeedBelief:
    """Expected speed limit per link state, altitude band and distance band, learnt online."""

    def __init__(
        self,
        model_speeds: StateSpeeds,
        bs_xyz_m: FloatArray,
        max_speed_mps: float,
        *,
        altitude_edges_m: Sequence[float] = (22.5, 30.0, 40.0),
        distance_edges_m: Sequence[float] = (50.0, 100.0, 200.0),
        state_strength_s: float = 10.0,
        bin_strength_s: float = 10.0,
        current_radius_m: float = 5.0,
    ) -> None:
        self.model_speeds = model_speeds
        bs = np.asarray(bs_xyz_m, dtype=np.float64).reshape(-1)
        if bs.shape != (3,) or not np.all(np.isfinite(bs)):
            raise InputError("bs_xyz_m must be one finite point (3,)")
        self.bs_xyz_m = bs
        self.max_speed_mps = _positive("max_speed_mps", max_speed_mps)
        self.altitude_edges_m = _edges("altitude_edges_m", altitude_edges_m)
        self.distance_edges_m = _edges("distance_edges_m", distance_edges_m)
        self.state_strength_s = _positive("state_strength_s", state_strength_s)
        self.bin_strength_s = _positive("bin_strength_s", bin_strength_s)
        self.current_radius_m = _positive("current_radius_m", current_radius_m)
        shape = (2, self.altitude_edges_m.size + 1, self.distance_edges_m.size + 1)
        self.weight_s = np.zeros(shape)  # sum of dt * label weight per (state, altitude band, distance band)
        self.ratio_sum_s = np.zeros(shape)  # sum of dt * label weight * q

    # -- bands ----------------------------------------------------------------------------------
    def bands(self, xyz_m: FloatArray) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """(altitude band, distance band) of points (..., 3)."""
        p = np.asarray(xyz_m, dtype=np.float64)
        a = np.searchsorted(self.altitude_edges_m, p[..., 2], side="right")
        d2d = np.hypot(p[..., 0] - self.bs_xyz_m[0], p[..., 1] - self.bs_xyz_m[1])
        d = np.searchsorted(self.distance_edges_m, d2d, side="right")
        return a.astype(np.intp), d.astype(np.intp)

    def _points(self, xyz_m: FloatArray) -> FloatArray:
        p = np.asarray(xyz_m, dtype=np.float64)
        if p.shape[-1:] != (3,) or not np.all(np.isfinite(p)):
            raise InputError(f"xyz_m must be finite points (..., 3), got shape {p.shape}")
        return p

    def _model(self, p: FloatArray) -> tuple[FloatArray, FloatArray]:
        v_los, v_nlos = (
            np.broadcast_to(np.asarray(v, dtype=np.float64), p.shape[:-1]) for v in self.model_speeds(p)
        )
        for name, v in (("LoS", v_los), ("NLoS", v_nlos)):
            if not np.all(np.isfinite(v)) or np.any(v <= 0):
                raise InputError(f"model_speeds gave a non-positive or non-finite {name} speed")
        return v_los, v_nlos

    # -- learning -------------------------------------------------------------------------------
    def observe(
        self, xyz_m: FloatArray, p_los: FloatArray, speed_limit_mps: FloatArray, dt_s: FloatArray
    ) -> None:
        """Learn from measured speed limits at positions (..., 3) held for ``dt_s`` each, labelled
        with the LoS probability (or 0/1 state) ``p_los`` there. Measured limits above
        ``max_speed_mps`` count as ``max_speed_mps`` (the limit the UAV can fly)."""
        p = self._points(xyz_m)
        shape = p.shape[:-1]
        pl = np.broadcast_to(np.asarray(p_los, dtype=np.float64), shape)
        v = np.broadcast_to(np.asarray(speed_limit_mps, dtype=np.float64), shape)
        dt = np.broadcast_to(np.asarray(dt_s, dtype=np.float64), shape)
        if not np.all((pl >= 0) & (pl <= 1)):
            raise InputError("p_los must lie in [0, 1]")
        if not np.all(np.isfinite(v)) or np.any(v <= 0):
            raise InputError("speed_limit_mps must be positive and finite")
        if not np.all(np.isfinite(dt)) or np.any(dt < 0):
            raise InputError("dt_s must be non-negative and finite")
        v_los, v_nlos = self._model(p)
        a, d = self.bands(p)
        v_meas = np.minimum(v, self.max_speed_mps)
        for s, label, v_model in ((LOS_STATE, pl, v_los), (NLOS_STATE, 1.0 - pl, v_nlos)):
            w = (dt * label).ravel()
            q = (v_model / v_meas).ravel()  # (1 / v_meas) / (1 / v_model)
            idx = (np.full(w.size, s), a.ravel(), d.ravel())
            np.add.at(self.weight_s, idx, w)
            np.add.at(self.ratio_sum_s, idx, w * q)

    def corrections(self) -> FloatArray:
        """The learnt slowness corrections r (2, n_altitude_bands, n_distance_bands)."""
        ws = self.weight_s.sum(axis=(1, 2))
        qs = self.ratio_sum_s.sum(axis=(1, 2))
        r_state = (self.state_strength_s + qs) / (self.state_strength_s + ws)
        tau = self.bin_strength_s
        return (tau * r_state[:, None, None] + self.ratio_sum_s) / (tau + self.weight_s)

    # -- queries --------------------------------------------------------------------------------
    def state_slowness_s_per_m(self, xyz_m: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Expected slowness in LoS and in NLoS at points (..., 3), each at least 1 / max_speed."""
        p = self._points(xyz_m)
        v_los, v_nlos = self._model(p)
        r = self.corrections()
        a, d = self.bands(p)
        floor = 1.0 / self.max_speed_mps
        return (
            np.maximum(r[LOS_STATE, a, d] / v_los, floor),
            np.maximum(r[NLOS_STATE, a, d] / v_nlos, floor),
        )

    def expected_slowness_s_per_m(
        self,
        xyz_m: FloatArray,
        p_los: FloatArray,
        *,
        current_m: FloatArray | None = None,
        measured_mps: float | None = None,
    ) -> FloatArray:
        """E[1/v] at points (..., 3) with LoS probability ``p_los``; with ``current_m`` and
        ``measured_mps`` the measured limit rules near the UAV (module docstring)."""
        p = self._points(xyz_m)
        pl = np.broadcast_to(np.asarray(p_los, dtype=np.float64), p.shape[:-1])
        if not np.all((pl >= 0) & (pl <= 1)):
            raise InputError("p_los must lie in [0, 1]")
        w_los, w_nlos = self.state_slowness_s_per_m(p)
        w = pl * w_los + (1.0 - pl) * w_nlos
        if (current_m is None) != (measured_mps is None):
            raise InputError("current_m and measured_mps go together")
        if current_m is not None and measured_mps is not None:
            c = np.asarray(current_m, dtype=np.float64).reshape(-1)
            if c.shape != (3,) or not np.all(np.isfinite(c)):
                raise InputError("current_m must be one finite point (3,)")
            v_now = min(_positive("measured_mps", measured_mps), self.max_speed_mps)
            dist = np.linalg.norm(p - c, axis=-1)
            r = self.current_radius_m
            omega = np.clip(2.0 - dist / r, 0.0, 1.0)
            w = omega / v_now + (1.0 - omega) * w
        return np.asarray(w, dtype=np.float64)

    def expected_speed_limit_mps(
        self,
        xyz_m: FloatArray,
        p_los: FloatArray,
        *,
        current_m: FloatArray | None = None,
        measured_mps: float | None = None,
    ) -> FloatArray:
        """The speed limit that gives the expected time, ``1 / E[1/v]``, at points (..., 3)."""
        w = self.expected_slowness_s_per_m(xyz_m, p_los, current_m=current_m, measured_mps=measured_mps)
        return np.minimum(1.0 / w, self.max_speed_mps)
