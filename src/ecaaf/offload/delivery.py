"""Delivery of a feature message over a fading downlink, with HARQ-like retransmissions.

A feature message of ``B`` bit goes from the serving BS to the UAV at average downlink SINR
``gamma`` (linear; the link budget's SINR of the step) over a bandwidth ``W``:

- **block fading**: the power gain ``g = |h|^2`` (``E[g] = 1``) stays constant over one
  transmission attempt and is independent from one attempt to the next. LoS: Rician with factor
  ``K`` (``2 (K + 1) g`` is noncentral chi-square with 2 degrees of freedom and noncentrality
  ``2 K``); NLoS: Rayleigh (``g ~ Exp(1)``, the ``K = 0`` case). Simon & Alouini, *Digital
  Communication over Fading Channels*, 2nd ed., Wiley 2005, Sec. 2.2.1; Goldsmith, *Wireless
  Communications*, CUP 2005, Sec. 3.2.1.
- **outage of one attempt**: an attempt has a slot of ``T`` seconds and fails when the
  instantaneous capacity cannot carry ``B`` bit within it,
  ``W T log2(1 + gamma g) < B``, i.e. ``g < g* = (2^(B / (W T)) - 1) / gamma`` (outage capacity:
  Goldsmith Sec. 4.2.4; Tse & Viswanath, *Fundamentals of Wireless Communication*, CUP 2005,
  Sec. 5.4.1). ``P_out = F_g(g*)``:

  - Rayleigh: ``P_out = 1 - exp(-g*)``;
  - Rician: ``P_out = 1 - Q_1(sqrt(2 K), sqrt(2 (K + 1) g*))`` (Marcum Q; evaluated exactly as
    the noncentral chi-square CDF, ``scipy.special.chndtr``).

- **air time**: a successful attempt takes ``B / (W log2(1 + gamma g)) <= T`` of its slot (the
  rate matched to the attempt's channel, as incremental redundancy does: Caire & Tuninetti,
  IEEE Trans. Inf. Theory 47(5), 2001); a failed attempt costs the whole slot (the NACK comes at
  its end).
- **retransmissions**: up to ``n = min(1 + max_retransmissions, floor(deadline / T))``
  attempts, so every attempt ends within the message's deadline. Attempts are assumed
  independent (a fresh fading draw, no combining of failed attempts: type-I HARQ, the
  conservative case; retransmissions one slot of 0.1 s apart are independent whenever the
  coherence time ``0.423 / f_D`` is shorter, i.e. above ~0.3 m/s at 2 GHz): delivery
  probability ``P = 1 - P_out^n``.
- **delay**: with ``q = P_out`` and ``tau = E[B / (W log2(1 + gamma g)) | g >= g*]``,
  the expected delay of a delivered message is
  ``tau + T sum_{k=1..n} (k-1) q^(k-1) (1-q) / P`` and the expected time the downlink is busy
  with one message (what a serial offloading loop waits for) is
  ``T (q + q^2 + ... + q^n) + tau P``.

Without fading (``K -> inf``, ``g = 1``) the model is a hard threshold again: every message is
delivered in ``B / C_dn`` (``C_dn = W log2(1 + gamma)``) when ``gamma >= 2^(B / (W T)) - 1`` and
lost otherwise, i.e. the threshold model with a threshold set by the message size and the slot.
``tau`` is a 16-node Gauss-Legendre quadrature over the survival probability of ``g``, graded
towards ``g*`` (Rayleigh: closed-form inverse; Rician: the inverse tabulated once per ``K`` with
``scipy.special.chndtrix``), so that no root finding runs per step.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import special

from ecaaf.config import OffloadConfig, RadioConfig
from ecaaf.errors import InputError

FloatArray = NDArray[np.float64]

#: The expected air time's quadrature: 16-node Gauss-Legendre in ``y`` on [0, 1] with the survival
#: ``s = P_s (1 - y^4)``: nodes crowd towards ``s = P_s`` (``g = g*``), where the air time of a
#: small message falls steeply from ``T``. ``_GL_NODES`` are ``s / P_s``, ``_GL_WEIGHTS``
#: ``4 y^3 w`` (summing to 1); relative error < 1e-3 against adaptive quadrature of the densities
#: for B = 1e4 to 1e6 bit over 10 MHz, SINR -15 to 40 dB, Rayleigh and K = 15 dB.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(16)
_GL_Y = (_GL_X + 1.0) / 2.0
_GL_NODES = 1.0 - _GL_Y**4
_GL_WEIGHTS = 4.0 * _GL_Y**3 * _GL_W / 2.0
#: Rayleigh at those nodes: ``g = -ln(P_s s/P_s) = g* - ln(s/P_s)`` (``P_s = exp(-g*)``), no log per node.
_GL_RAYLEIGH_OFFSET = -np.log(_GL_NODES)
#: Below this success probability of one attempt the expected air time of a success is taken at
#: the slot's end (``tau -> T`` as ``P_s -> 0``; the survival inverse loses precision there).
_TINY_SUCCESS = 1e-12


def _db_to_linear(x_db: float) -> float:
    """``10^(x/10)``; ``inf`` beyond the float range (an absurdly high SINR delivers at once)."""
    try:
        return 10.0 ** (x_db / 10.0)
    except OverflowError:
        return math.inf


def rician_k_linear(k_db: float) -> float:
    """Rician K factor in dB -> linear power ratio (LoS / scattered)."""
    return float(10.0 ** (float(k_db) / 10.0))


def attempts_within(max_retransmissions: int, slot_s: float, deadline_s: float) -> int:
    """Attempts a message may get: ``min(1 + max_retransmissions, floor(deadline / slot))``."""
    m = int(max_retransmissions)
    if m < 0:
        raise InputError(f"max_retransmissions must be >= 0 (got {max_retransmissions})")
    if not (math.isfinite(slot_s) and slot_s > 0):
        raise InputError(f"slot_s must be a positive finite number (got {slot_s})")
    fit = math.floor(deadline_s / slot_s + 1e-9)  # 1e-9: a deadline of exactly n slots allows n
    if fit < 1:
        raise InputError(f"deadline_s ({deadline_s}) must allow at least one slot of {slot_s} s")
    return min(1 + m, fit)


def required_gain(
    sinr_db: ArrayLike, message_bits: ArrayLike, bandwidth_hz: float, slot_s: float
) -> FloatArray:
    """``g* = (2^(B / (W T)) - 1) / gamma``: the power gain an attempt needs (0 for an empty
    message, ``inf`` at zero SINR)."""
    s = np.asarray(sinr_db, dtype=np.float64)
    b = np.asarray(message_bits, dtype=np.float64)
    if np.any(np.isnan(s)):
        raise InputError("downlink_sinr_db must not contain NaN")
    if np.any(np.isnan(b)) or np.any(b < 0):
        raise InputError("message_bits must be non-negative numbers")
    gamma = np.power(10.0, s / 10.0)
    need = np.expm1(b / (bandwidth_hz * slot_s) * math.log(2.0))  # 2^R - 1, exact for small R
    with np.errstate(divide="ignore", invalid="ignore"):
        g = np.where(need > 0, need / gamma, 0.0)
    return np.asarray(g, dtype=np.float64)


def fading_cdf(g: ArrayLike, k_linear: ArrayLike) -> FloatArray:
    """``P(|h|^2 < g)`` for unit-mean Rician fading of factor ``K`` (``K = 0``: Rayleigh)."""
    x = np.asarray(g, dtype=np.float64)
    k = np.asarray(k_linear, dtype=np.float64)
    rayleigh = -np.expm1(-np.maximum(x, 0.0))
    with np.errstate(invalid="ignore", over="ignore"):
        rician = special.chndtr(2.0 * (k + 1.0) * np.maximum(x, 0.0), 2.0, 2.0 * k)
    out = np.where(k > 0, rician, rayleigh)
    return np.asarray(np.where(np.isinf(x), 1.0, out), dtype=np.float64)


def fading_quantile(cdf: ArrayLike, k_linear: float) -> FloatArray:
    """The gain ``g`` with ``P(|h|^2 < g) = cdf``, for ``cdf`` in [0, 1) (``K = 0``: Rayleigh)."""
    c = np.asarray(cdf, dtype=np.float64)
    k = float(k_linear)
    if k > 0:
        return np.asarray(special.chndtrix(c, 2.0, 2.0 * k) / (2.0 * (k + 1.0)), dtype=np.float64)
    return np.asarray(-np.log1p(-c), dtype=np.float64)


def fading_survival_inverse(s: ArrayLike, k_linear: float) -> FloatArray:
    """The gain ``g`` with ``P(|h|^2 >= g) = s``, for ``s`` in (0, 1] (exact, slow for Rician)."""
    p = np.asarray(s, dtype=np.float64)
    if float(k_linear) > 0:
        return fading_quantile(1.0 - p, k_linear)
    with np.errstate(divide="ignore"):
        return np.asarray(-np.log(p), dtype=np.float64)


class SurvivalInverseTable:
    """``g(s)`` of Rician fading for one ``K``, tabulated once and interpolated linearly in the
    logit of the survival ``z = ln(s / (1 - s))`` (both tails resolved; relative error < 1e-4
    against :func:`fading_survival_inverse`): the per-step quadrature then needs no root finding."""

    Z_MAX = 36.0  # s from 2.3e-16 to 1 - 2.3e-16
    POINTS = 2881  # z step 0.025

    def __init__(self, k_linear: float) -> None:
        self.k = float(k_linear)
        self.z, self.g = _survival_inverse_nodes(self.k, self.Z_MAX, self.POINTS)

    def __call__(self, s: ArrayLike) -> FloatArray:
        p = np.asarray(s, dtype=np.float64)
        with np.errstate(divide="ignore"):
            z = np.log(p) - np.log1p(-p)
        return np.asarray(np.interp(z, self.z, self.g), dtype=np.float64)


@functools.lru_cache(maxsize=8)
def _survival_inverse_nodes(k_linear: float, z_max: float, points: int) -> tuple[FloatArray, FloatArray]:
    """The table's (z, g) nodes (read-only), computed once per K: every mission's offloading
    model builds one, and the Rician quantiles cost ~20 ms, a seventh of an env reset."""
    z = np.linspace(-z_max, z_max, points)
    # cdf = 1 - s = expit(-z) computed directly, so the lower tail keeps its precision
    g = fading_quantile(special.expit(-z), k_linear)
    for a in (z, g):
        a.flags.writeable = False
    return z, g


def outage_probability(
    sinr_db: ArrayLike, message_bits: ArrayLike, bandwidth_hz: float, slot_s: float, k_linear: ArrayLike
) -> FloatArray:
    """Outage of one attempt: ``P(W T log2(1 + gamma |h|^2) < B)`` (module doc)."""
    return fading_cdf(required_gain(sinr_db, message_bits, bandwidth_hz, slot_s), k_linear)


@dataclass(frozen=True)
class DeliveryStats:
    """Delivery of one message (arrays broadcast over the inputs; times in s)."""

    attempt_outage: FloatArray  # P_out of one attempt
    probability: FloatArray  # P = 1 - P_out^n, delivered within the deadline
    delay_s: FloatArray  # expected delay of a delivered message (its last attempt's air time included)
    busy_s: FloatArray  # expected downlink time spent on the message, delivered or not
    success_airtime_s: FloatArray  # tau: expected air time of a successful attempt


class DownlinkDelivery:
    """The configured delivery model: bandwidth ``W``, slot ``T``, ``n`` attempts, LoS Rician ``K``.

    :meth:`stats` is the vectorised closed form (the planner's speed field), :meth:`stats_one`
    the same for one message in scalar arithmetic (the mission's per-step decision) and
    :meth:`draw` one message's fate.
    """

    def __init__(self, bandwidth_hz: float, slot_s: float, attempts: int, los_k_linear: float) -> None:
        if not (math.isfinite(bandwidth_hz) and bandwidth_hz > 0):
            raise InputError(f"bandwidth_hz must be a positive finite number (got {bandwidth_hz})")
        if not (math.isfinite(slot_s) and slot_s > 0):
            raise InputError(f"slot_s must be a positive finite number (got {slot_s})")
        if int(attempts) < 1:
            raise InputError(f"attempts must be >= 1 (got {attempts})")
        if not (math.isfinite(los_k_linear) and los_k_linear >= 0):
            raise InputError(f"los_k_linear must be a non-negative number (got {los_k_linear})")
        self.bandwidth_hz, self.slot_s = float(bandwidth_hz), float(slot_s)
        self.attempts, self.los_k = int(attempts), float(los_k_linear)
        self._rate_per_bit = math.log(2.0) / (self.bandwidth_hz * self.slot_s)  # ln 2 / (W T)
        self._los_inverse = SurvivalInverseTable(self.los_k) if self.los_k > 0 else None

    @classmethod
    def from_config(cls, offload: OffloadConfig, radio: RadioConfig) -> DownlinkDelivery:
        """``W = radio.downlink_bandwidth_hz``, ``K = radio.los_rician_k_db``, the offload section's
        slot, retransmissions and deadline."""
        n = attempts_within(
            offload.downlink_max_retransmissions, offload.downlink_slot_s, offload.downlink_deadline_s
        )
        return cls(
            radio.downlink_bandwidth_hz, offload.downlink_slot_s, n, rician_k_linear(radio.los_rician_k_db)
        )

    def _gains_at_nodes(self, g_star: FloatArray, p_s: FloatArray, los: NDArray[np.bool_]) -> FloatArray:
        """``g`` at the quadrature's survival nodes ``P_s s_i`` (inputs (m, 1), result (m, 16)):
        Rayleigh in closed form, LoS from the table."""
        g = g_star + _GL_RAYLEIGH_OFFSET
        if self._los_inverse is not None and np.any(los):
            rows = los[:, 0]
            g[rows] = self._los_inverse(p_s[rows] * _GL_NODES)
        return np.asarray(g, dtype=np.float64)

    def stats(
        self, sinr_db: ArrayLike, message_bits: ArrayLike, los: ArrayLike | None = None
    ) -> DeliveryStats:
        """Outage, delivery probability and expected delays (module doc), elementwise."""
        w, t, n = self.bandwidth_hz, self.slot_s, self.attempts
        g_star = required_gain(sinr_db, message_bits, w, t)
        gamma = np.power(10.0, np.asarray(sinr_db, dtype=np.float64) / 10.0)
        bits = np.asarray(message_bits, dtype=np.float64)
        los_b = np.zeros((), dtype=bool) if los is None else np.asarray(los, dtype=bool)
        gamma, bits, los_b, g_star = np.broadcast_arrays(gamma, bits, los_b, g_star)
        q = -np.expm1(-g_star)  # Rayleigh; inf -> 1
        if self.los_k > 0 and np.any(los_b):
            q = np.where(los_b, fading_cdf(g_star, self.los_k), q)
        p_s = 1.0 - q
        # tau by Gauss-Legendre over the survival s in (0, P_s], where a success is possible
        tau = np.where(bits > 0, t, 0.0)  # tau -> T as P_s -> 0; nothing to send: 0
        act = (p_s > _TINY_SUCCESS) & (bits > 0)
        if np.any(act):
            g = self._gains_at_nodes(g_star[act][:, None], p_s[act][:, None], los_b[act][:, None])
            tau[act] = self._mean_airtime(bits[act][:, None], gamma[act][:, None], g)
        prob = 1.0 - q**n
        reach = np.ones_like(q)  # P(attempt k is made) = q^(k-1)
        failed = np.zeros_like(q)  # sum_k q^k: expected failed attempts
        retries = np.zeros_like(q)  # sum_k (k-1) q^(k-1) (1-q): failures before a success
        for j in range(n):
            retries = retries + j * reach * (1.0 - q)
            reach = reach * q
            failed = failed + reach
        with np.errstate(divide="ignore", invalid="ignore"):
            delay = np.where(prob > 0, tau + t * retries / np.where(prob > 0, prob, 1.0), np.inf)
        busy = t * failed + tau * prob
        return DeliveryStats(q, prob, delay, busy, np.asarray(tau, dtype=np.float64))

    def _mean_airtime(self, bits: ArrayLike, gamma: ArrayLike, g: FloatArray) -> FloatArray:
        """Quadrature sum of ``min(B / (W log2(1 + gamma g)), T)`` over the nodes (last axis)."""
        x = np.log1p(np.asarray(gamma) * g)  # ln(1 + gamma g) > 0 at the nodes
        air = np.asarray(bits) * (math.log(2.0) / self.bandwidth_hz) / x
        np.minimum(air, self.slot_s, out=air)
        return np.asarray(air @ _GL_WEIGHTS, dtype=np.float64)

    def _scalar_inputs(self, sinr_db: float, message_bits: float) -> tuple[float, float]:
        s, b = float(sinr_db), float(message_bits)
        if math.isnan(s):
            raise InputError("downlink_sinr_db must not be NaN")
        if math.isnan(b) or b < 0:
            raise InputError(f"message_bits must be a non-negative number (got {message_bits})")
        return s, b

    def _g_star(self, gamma: float, bits: float) -> float:
        need = math.expm1(bits * self._rate_per_bit)  # 2^(B / (W T)) - 1
        if need <= 0:
            return 0.0
        return need / gamma if gamma > 0 else math.inf

    def stats_one(
        self, sinr_db: float, message_bits: float, los: bool | None = None
    ) -> tuple[float, float, float, float]:
        """(attempt outage, delivery probability, expected delay of a delivered message, expected
        busy time), s, for one message: :meth:`stats` in scalar arithmetic."""
        s, b = self._scalar_inputs(sinr_db, message_bits)
        if b == 0:
            return 0.0, 1.0, 0.0, 0.0
        t, n = self.slot_s, self.attempts
        gamma = _db_to_linear(s)
        g_star = self._g_star(gamma, b)
        rician = bool(los) and self._los_inverse is not None
        if math.isinf(g_star):
            q = 1.0
        elif rician:
            q = float(special.chndtr(2.0 * (self.los_k + 1.0) * g_star, 2.0, 2.0 * self.los_k))
        else:
            q = -math.expm1(-g_star)
        p_s = 1.0 - q
        if p_s > _TINY_SUCCESS:
            if rician and self._los_inverse is not None:
                g = self._los_inverse(p_s * _GL_NODES)
            else:
                g = g_star + _GL_RAYLEIGH_OFFSET
            tau = float(self._mean_airtime(b, gamma, g))
        else:
            tau = t
        reach, failed, retries = 1.0, 0.0, 0.0
        for j in range(n):
            retries += j * reach * (1.0 - q)
            reach *= q
            failed += reach
        prob = 1.0 - q**n
        delay = tau + t * retries / prob if prob > 0 else math.inf
        return q, prob, delay, t * failed + tau * prob

    def draw(
        self, rng: np.random.Generator, sinr_db: float, message_bits: float, los: bool | None = None
    ) -> float | None:
        """One message's fate: its downlink delay in s (failed slots + the successful attempt's
        air time), or ``None`` when all ``n`` attempts fail.

        Always draws ``2 n`` standard normals (the in-phase and quadrature parts of each
        attempt's scattered component), whatever the outcome, so message ``i`` gets the same
        draws whatever happened before it: ``|h|^2 = ((sqrt(2K) + z_1)^2 + z_2^2) / (2 (K + 1))``
        (Rayleigh at ``K = 0``).
        """
        s, b = self._scalar_inputs(sinr_db, message_bits)
        z = rng.standard_normal((self.attempts, 2))
        if b == 0:
            return 0.0
        k = self.los_k if los else 0.0
        gamma = _db_to_linear(s)
        g_star = self._g_star(gamma, b)
        a = math.sqrt(2.0 * k)
        for j in range(self.attempts):
            g = ((a + float(z[j, 0])) ** 2 + float(z[j, 1]) ** 2) / (2.0 * (k + 1.0))
            if g >= g_star:
                airtime = min(b / (self.bandwidth_hz * math.log2(1.0 + gamma * g)), self.slot_s)
                return j * self.slot_s + airtime
        return None
