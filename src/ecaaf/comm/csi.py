"""CSI-based LoS/NLoS inference at the BS (paper Sec. IV-A): K-factor moment estimator + threshold.

Fast fading, unit mean power E|h|^2 = 1: LoS is Rician with factor K,
h = sqrt(K/(K+1)) e^(j phi) + sqrt(1/(K+1)) w, NLoS is Rayleigh, h = w, w ~ CN(0, 1), phi uniform.

Greenstein, Michelson, Erceg (IEEE Commun. Lett. 3(6), 1999), moment method: with the sample
mean Ga and the (unbiased, ddof = 1) sample variance V of |h|^2 over N samples,
K^ = sqrt(Ga^2 - V) / (Ga - sqrt(Ga^2 - V)), and K^ = 0 when Ga^2 < V (no specular part).

Decision: LoS when K^ > t, t = 10^(k_threshold_db/10). Algebra turns it into a test on the
squared coefficient of variation of |h|^2 that needs no square roots:
K^ > t  <=>  V / Ga^2 < (1 + 2t) / (1 + t)^2.
The *expected* error rates use that form with |h|^2 drawn directly from its distributions
(LoS: scaled non-central chi-square with 2 degrees of freedom, non-centrality 2K, scale
1/(2(K+1)); NLoS: exponential of mean 1), an independent route from the complex samples and
the estimator used by :meth:`CsiLosInference.infer`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ecaaf.comm._checks import bool_array, finite_array
from ecaaf.config import CsiConfig
from ecaaf.errors import InputError


def csi_samples(los: Any, n: int, k_db: float, rng: np.random.Generator) -> NDArray[np.complex128]:
    """N unit-power fading samples per link, shape ``los.shape + (n,)``: Rician(K) if LoS else Rayleigh."""
    los_b = bool_array(los, "los")
    if not isinstance(n, (int, np.integer)) or n < 2:
        raise InputError(f"n = {n!r} CSI samples per link; allowed: an integer >= 2")
    k = float(10.0 ** (float(finite_array(k_db, "k_db", -50.0, 60.0)) / 10.0))
    shape = (*los_b.shape, int(n))
    w = (rng.standard_normal(shape) + 1j * rng.standard_normal(shape)) / np.sqrt(2.0)
    phase = rng.uniform(0.0, 2.0 * np.pi, size=(*los_b.shape, 1))
    rician = np.sqrt(k / (k + 1.0)) * np.exp(1j * phase) + np.sqrt(1.0 / (k + 1.0)) * w
    return np.asarray(np.where(los_b[..., None], rician, w))


def greenstein_k_factor(h: Any) -> NDArray[np.float64]:
    """Moment estimate of the linear Rician K per row (last axis = samples); 0 when Ga^2 < V."""
    p = np.abs(np.asarray(h)) ** 2
    if p.ndim == 0 or p.shape[-1] < 2:
        raise InputError("h needs at least 2 samples along its last axis")
    if not np.all(np.isfinite(p)):
        raise InputError("h contains NaN or infinity")
    ga = p.mean(axis=-1)
    v = p.var(axis=-1, ddof=1)
    disc = ga**2 - v
    root = np.sqrt(np.maximum(disc, 0.0))
    denom = ga - root
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.where(denom > 0, root / np.where(denom > 0, denom, 1.0), np.inf)
    return np.asarray(np.where(disc < 0, 0.0, k))


def decide_los_from_power(power: NDArray[np.float64], k_threshold_db: float) -> NDArray[np.bool_]:
    """K^ > t evaluated as V/Ga^2 < (1 + 2t)/(1 + t)^2 on |h|^2 samples (last axis)."""
    t = 10.0 ** (k_threshold_db / 10.0)
    ga = power.mean(axis=-1)
    v = power.var(axis=-1, ddof=1)
    return np.asarray(v < ga**2 * (1.0 + 2.0 * t) / (1.0 + t) ** 2)


@dataclass(frozen=True)
class ErrorRates:
    """P(say NLoS | LoS) = ``miss_los`` and P(say LoS | NLoS) = ``false_los``, with trial count."""

    miss_los: float
    false_los: float
    trials: int

    def accuracy(self, los_fraction: float = 0.5) -> float:
        """Probability of a correct decision when a fraction ``los_fraction`` of links is LoS."""
        return 1.0 - los_fraction * self.miss_los - (1.0 - los_fraction) * self.false_los


@dataclass
class CsiTally:
    """Counts of a mission's CSI verdicts against the true link state."""

    los_reports: int = 0  # verdicts on links that were LoS
    nlos_reports: int = 0
    missed_los: int = 0  # LoS links said NLoS
    false_los: int = 0  # NLoS links said LoS

    def record(self, true_los: bool, inferred_los: bool) -> None:
        if true_los:
            self.los_reports += 1
            self.missed_los += int(not inferred_los)
        else:
            self.nlos_reports += 1
            self.false_los += int(inferred_los)

    def to_dict(self) -> dict[str, float | int | None]:
        """The counts and the realised rates (None where no such link was reported)."""
        return {
            "los_reports": self.los_reports,
            "nlos_reports": self.nlos_reports,
            "missed_los": self.missed_los,
            "false_los": self.false_los,
            "miss_los_rate": self.missed_los / self.los_reports if self.los_reports else None,
            "false_los_rate": self.false_los / self.nlos_reports if self.nlos_reports else None,
        }


class CsiLosInference:
    """The BS's LoS classifier: N CSI samples, Greenstein K^, threshold ``cfg.k_threshold_db``."""

    def __init__(self, cfg: CsiConfig, k_db: float) -> None:
        self.cfg = cfg
        self.k_db = float(finite_array(k_db, "k_db", -50.0, 60.0))

    @property
    def threshold_linear(self) -> float:
        return float(10.0 ** (self.cfg.k_threshold_db / 10.0))

    def estimate_k(self, true_los: Any, rng: np.random.Generator) -> NDArray[np.float64]:
        """K^ (linear) from freshly drawn CSI for each link."""
        return greenstein_k_factor(csi_samples(true_los, self.cfg.samples, self.k_db, rng))

    def infer(self, true_los: Any, rng: np.random.Generator) -> NDArray[np.bool_]:
        """Inferred LoS (True) per link, same shape as ``true_los``."""
        return np.asarray(self.estimate_k(true_los, rng) > self.threshold_linear)

    def empirical_error_rates(self, rng: np.random.Generator, trials: int = 20_000) -> ErrorRates:
        """Monte Carlo of :meth:`infer` itself on ``trials`` LoS and ``trials`` NLoS links."""
        miss = 1.0 - float(self.infer(np.ones(trials, dtype=bool), rng).mean())
        false = float(self.infer(np.zeros(trials, dtype=bool), rng).mean())
        return ErrorRates(miss, false, trials)

    def expected_error_rates(self, rng: np.random.Generator, trials: int = 200_000) -> ErrorRates:
        """Independent expectation: |h|^2 from its exact distributions, decision in CV^2 form."""
        n, k = self.cfg.samples, 10.0 ** (self.k_db / 10.0)
        chunk = max(1, 2_000_000 // n)
        said_los_when_los = said_los_when_nlos = 0
        done = 0
        while done < trials:
            m = min(chunk, trials - done)
            p_los = rng.noncentral_chisquare(2.0, 2.0 * k, size=(m, n)) / (2.0 * (k + 1.0))
            p_nlos = rng.exponential(1.0, size=(m, n))
            said_los_when_los += int(decide_los_from_power(p_los, self.cfg.k_threshold_db).sum())
            said_los_when_nlos += int(decide_los_from_power(p_nlos, self.cfg.k_threshold_db).sum())
            done += m
        return ErrorRates(1.0 - said_los_when_los / trials, said_los_when_nlos / trials, trials)
