"""CSI samples, the Greenstein-Michelson-Erceg K estimator and the LoS classifier's error rates."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from ecaaf.comm.csi import CsiLosInference, csi_samples, decide_los_from_power, greenstein_k_factor
from ecaaf.config import CsiConfig
from ecaaf.errors import InputError


def test_samples_unit_power_and_rician_moments() -> None:
    rng = np.random.default_rng(0)
    los = np.array([True, False])
    h = csi_samples(los, 200_000, 10.0, rng)
    assert h.shape == (2, 200_000)
    p = np.abs(h) ** 2
    np.testing.assert_allclose(p.mean(axis=1), [1.0, 1.0], rtol=0.01)
    # Rician K = 10: var|h|^2 = (1 + 2K)/(1 + K)^2 = 21/121; Rayleigh: var = 1.
    assert p[0].var() == pytest.approx(21 / 121, rel=0.03)
    assert p[1].var() == pytest.approx(1.0, rel=0.03)


def test_estimator_closed_form_and_zero_branch() -> None:
    # |h|^2 = [1, 3]: Ga = 2, V (ddof=1) = 2, Ga^2 - V = 2 -> K = sqrt2 / (2 - sqrt2).
    h = np.sqrt(np.array([1.0, 3.0]))
    assert greenstein_k_factor(h) == pytest.approx(np.sqrt(2) / (2 - np.sqrt(2)))
    # |h|^2 = [0, 0, 3]: Ga = 1, V = 3 > Ga^2 -> K = 0 (no specular part).
    assert greenstein_k_factor(np.sqrt(np.array([0.0, 0.0, 3.0]))) == 0.0
    assert greenstein_k_factor(np.ones(4)) == np.inf  # constant envelope: pure LoS


def test_estimator_bias_shrinks_with_n() -> None:
    rng = np.random.default_rng(1)
    k_true = 10.0
    bias = []
    for n in (16, 64, 256, 1024):
        k = greenstein_k_factor(csi_samples(np.ones(3000, dtype=bool), n, 10.0, rng))
        bias.append(abs(np.median(k) - k_true))
    assert bias[-1] < 0.15 * k_true
    assert bias[0] > bias[-1]
    assert all(b1 >= b2 * 0.8 for b1, b2 in itertools.pairwise(bias))  # trend, MC-noise tolerant


def test_cv2_decision_equals_estimator_threshold() -> None:
    rng = np.random.default_rng(2)
    h = csi_samples(rng.random(5000) < 0.5, 12, 6.0, rng)
    for thr_db in (-3.0, 3.0, 8.0):
        a = greenstein_k_factor(h) > 10 ** (thr_db / 10)
        b = decide_los_from_power(np.abs(h) ** 2, thr_db)
        assert np.mean(a == b) > 0.9995  # equal up to floating-point ties


@pytest.mark.parametrize(("n", "k_db", "thr_db"), [(32, 15.0, 3.0), (16, 3.0, 3.0), (8, 6.0, 0.0)])
def test_error_rates_match_independent_expectation(n: int, k_db: float, thr_db: float) -> None:
    inf = CsiLosInference(CsiConfig(samples=n, k_threshold_db=thr_db), k_db)
    emp = inf.empirical_error_rates(np.random.default_rng(10), trials=20_000)
    exp = inf.expected_error_rates(np.random.default_rng(20), trials=100_000)
    for e, x in ((emp.miss_los, exp.miss_los), (emp.false_los, exp.false_los)):
        se = np.sqrt(max(x * (1 - x), 1e-6) * (1 / 20_000 + 1 / 100_000))
        assert abs(e - x) < 4 * se + 1e-4


def test_default_configuration_error_rates() -> None:
    # Defaults: N = 32, threshold 3 dB, K = 15 dB -> LoS is never missed, ~5 % false LoS;
    # ~97 % accuracy for balanced links, at or above the 90-95 % of published CSI identifiers.
    inf = CsiLosInference(CsiConfig(), 15.0)
    r = inf.expected_error_rates(np.random.default_rng(3), trials=50_000)
    assert r.miss_los < 1e-3
    assert 0.02 < r.false_los < 0.08
    assert r.accuracy() > 0.95
    # More samples -> fewer errors.
    r8 = CsiLosInference(CsiConfig(samples=8), 15.0).expected_error_rates(np.random.default_rng(3), 20_000)
    assert r8.false_los > r.false_los


def test_infer_shape_and_determinism() -> None:
    inf = CsiLosInference(CsiConfig(), 15.0)
    truth = np.array([[True, False, True], [False, False, True]])
    a = inf.infer(truth, np.random.default_rng(4))
    b = inf.infer(truth, np.random.default_rng(4))
    assert a.shape == truth.shape
    np.testing.assert_array_equal(a, b)


def test_bad_input() -> None:
    rng = np.random.default_rng(0)
    with pytest.raises(InputError, match="los"):
        csi_samples(np.array([0, 2]), 8, 15.0, rng)
    with pytest.raises(InputError, match="n ="):
        csi_samples(np.array([True]), 1, 15.0, rng)
    with pytest.raises(InputError, match="k_db"):
        csi_samples(np.array([True]), 8, np.nan, rng)
    with pytest.raises(InputError, match="NaN"):
        greenstein_k_factor(np.array([1.0, np.nan]))


def test_tally_counts_verdicts_against_the_truth() -> None:
    from ecaaf.comm.csi import CsiTally

    t = CsiTally()
    assert t.to_dict()["miss_los_rate"] is None and t.to_dict()["false_los_rate"] is None
    for true_los, said in [(True, True), (True, False), (False, False), (False, True), (False, False)]:
        t.record(true_los, said)
    d = t.to_dict()
    assert (d["los_reports"], d["nlos_reports"], d["missed_los"], d["false_los"]) == (2, 3, 1, 1)
    assert d["miss_los_rate"] == 0.5 and d["false_los_rate"] == 1 / 3
