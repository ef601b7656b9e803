"""Table 1 statistics against scipy.stats on known data."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import stats

from ecaaf.experiments.report import (
    PAPER_TABLE1,
    build_summary,
    format_table1,
    mean_interval,
    paired_difference,
)
from ecaaf.sim.metrics import MissionMetrics

DATA = np.array([3.1, 4.7, 2.2, 5.9, 4.4, 3.8, 6.1, 2.9])


def test_mean_interval_matches_scipy() -> None:
    est = mean_interval(DATA)
    lo, hi = stats.t.interval(0.95, len(DATA) - 1, loc=DATA.mean(), scale=stats.sem(DATA))
    assert est.value == pytest.approx(DATA.mean())
    assert (est.ci_low, est.ci_high) == (pytest.approx(lo), pytest.approx(hi))
    est90 = mean_interval(DATA, 0.9)
    lo90, hi90 = stats.t.interval(0.9, len(DATA) - 1, loc=DATA.mean(), scale=stats.sem(DATA))
    assert (est90.ci_low, est90.ci_high) == (pytest.approx(lo90), pytest.approx(hi90))


def test_paired_difference_matches_ttest_rel() -> None:
    other = DATA + np.array([0.5, -0.2, 0.9, 0.1, 0.4, 0.7, -0.1, 0.3])
    est = paired_difference(other, DATA)
    ci = stats.ttest_rel(other, DATA).confidence_interval(0.95)
    assert est.value == pytest.approx(float(np.mean(other - DATA)))
    assert (est.ci_low, est.ci_high) == (pytest.approx(ci.low), pytest.approx(ci.high))


def test_single_sample_has_no_interval() -> None:
    est = mean_interval([2.0])
    assert est.value == 2.0 and est.ci_low is None and est.ci_high is None


def _m(strategy: str, dist: float, dur: float, up: float, nlos: float) -> MissionMetrics:
    return MissionMetrics(strategy, "arrived", True, dist, dur, up, nlos, 0.0, 0.0, 0, 0, 1.0)


def test_summary_totals_and_paired_differences() -> None:
    rng = np.random.default_rng(0)
    recs = []
    for _ in range(6):
        d, t = rng.uniform(200, 400), rng.uniform(30, 80)
        recs.append(
            {
                "baseline": _m("baseline", d, t, rng.uniform(12, 16), rng.uniform(30, 60)),
                "ecaaf": _m("ecaaf", d * 1.05, t * 0.8, rng.uniform(15, 18), rng.uniform(15, 35)),
            }
        )
    s = build_summary(recs, ["baseline", "ecaaf"])
    dist = np.array([r["ecaaf"].distance_m for r in recs])
    total = s["table1"]["ecaaf"]["total_distance_km"]
    assert total["value"] == pytest.approx(dist.sum() / 1e3)
    lo, hi = stats.t.interval(0.95, 5, loc=dist.mean(), scale=stats.sem(dist))
    assert (total["ci_low"], total["ci_high"]) == (pytest.approx(6 * lo / 1e3), pytest.approx(6 * hi / 1e3))
    up = np.array([r["ecaaf"].mean_uplink_mbps for r in recs])
    assert s["table1"]["ecaaf"]["mean_uplink_mbps"]["value"] == pytest.approx(up.mean())
    dur_b = np.array([r["baseline"].duration_s for r in recs])
    dur_e = np.array([r["ecaaf"].duration_s for r in recs])
    diff = s["paired_vs_reference"]["ecaaf"]["total_duration_s"]
    ci = stats.ttest_rel(dur_e, dur_b).confidence_interval(0.95)
    assert diff["value"] == pytest.approx((dur_e - dur_b).sum())
    assert (diff["ci_low"], diff["ci_high"]) == (pytest.approx(6 * ci.low), pytest.approx(6 * ci.high))
    assert "baseline" not in s["paired_vs_reference"]
    json.dumps(s, allow_nan=False)  # strict JSON
    text = format_table1(s)
    assert f"({PAPER_TABLE1['ecaaf']['total_duration_s']:g})" in text and "Paired difference" in text
    assert "WARNING" not in text and s["table1"]["ecaaf"]["missions_with_collisions"] == 0
    recs[2]["ecaaf"] = MissionMetrics("ecaaf", "collision", False, 10.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0, 1, 1.0)
    s2 = build_summary(recs, ["baseline", "ecaaf"])
    assert s2["table1"]["ecaaf"]["arrived"] == 5
    assert "WARNING: ecaaf: 1 of 6 missions collided" in format_table1(s2)


def test_bootstrap_interval_matches_scipy_and_is_deterministic() -> None:
    from ecaaf.experiments.report import bootstrap_interval

    est = bootstrap_interval(DATA, np.random.default_rng(5), resamples=2000)
    ref = stats.bootstrap(
        (DATA,), np.mean, n_resamples=2000, method="percentile", rng=np.random.default_rng(5)
    ).confidence_interval
    assert (est.ci_low, est.ci_high) == (ref.low, ref.high)
    t = mean_interval(DATA)
    assert abs(est.ci_low - t.ci_low) < 0.5 and abs(est.ci_high - t.ci_high) < 0.5  # same ballpark
    const = bootstrap_interval([2.0, 2.0, 2.0], np.random.default_rng(0))
    assert (const.ci_low, const.ci_high) == (2.0, 2.0)


def test_summary_bootstrap_block() -> None:
    recs = [{"baseline": _m("baseline", 100.0 + i, 10.0 * i, 14.0, 40.0 + i)} for i in range(5)]
    s1 = build_summary(recs, ["baseline"], bootstrap_resamples=500, rng=np.random.default_rng(1))
    s2 = build_summary(recs, ["baseline"], bootstrap_resamples=500, rng=np.random.default_rng(1))
    assert s1 == s2 and s1["table1_bootstrap"]["resamples"] == 500
    tot = s1["table1_bootstrap"]["baseline"]["total_distance_km"]
    assert tot["value"] == pytest.approx(0.51) and tot["ci_low"] < 0.51 < tot["ci_high"]
    assert "table1_bootstrap" not in build_summary(recs, ["baseline"])
