"""Table 1 of the paper (Sec. V-B) with 95 % confidence intervals and paired differences.

Per strategy, over the campaign's tests:

* total distance (km) and total duration (s) — *summed* over tests, as the paper reports them;
  the CI of a total is n times the t-based CI of the per-test mean;
* average uplink capacity (Mbit/s) and average NLoS distance ratio (%) — the mean over tests of
  each mission's time-averaged uplink and distance ratio, with a t-based CI.

Paired differences against the reference strategy (Baseline) use the per-test differences
(same city, same endpoints), t-based, scaled by n for totals. All tests are included, arrived
or not; the arrival count is reported beside the table, and the counts of missions that ended
``stalled`` or ``left_area`` (planner defects, not verdicts on the destination) below it when
there are any. A CI needs n >= 2 (else ``None``).
Optionally, percentile-bootstrap CIs of the Table 1 columns are added (``table1_bootstrap``).

Below Table 1, the safety figures of every mission (:mod:`ecaaf.sim.safety`): one line over all
missions (:func:`safety_line`), then per strategy (:func:`build_safety_summary`,
:func:`format_safety`): collisions, the smallest
clearance to a building, the altitude range and the rows outside its bounds, the largest speed
over the limit in force and the steps above it, the steps flown on each fallback, the end
reasons; with faults enabled, per fault kind the faults injected and survived.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy import stats

from ecaaf.config import FAULT_KINDS
from ecaaf.sim.metrics import NUMERIC_METRICS, MissionMetrics
from ecaaf.sim.safety import ALTITUDE_TOL_M, SPEED_TOL_MPS, MissionSafety
from ecaaf.sim.trace import END_REASONS

if TYPE_CHECKING:
    from ecaaf.config import Scenario

#: End reasons that are planner defects, counted per strategy beside the arrivals (Table 1 warns
#: when any occurred): what a mission that ended so did.
DEFECT_END_REASONS: dict[str, str] = {
    "stalled": "stalled (no progress though the planner's field reaches the destination)",
    "left_area": "left the area",
}

#: (Table 1 column, metric field, aggregation, scale to the column's unit).
TABLE1_COLUMNS: tuple[tuple[str, str, str, float], ...] = (
    ("total_distance_km", "distance_m", "sum", 1e-3),
    ("total_duration_s", "duration_s", "sum", 1.0),
    ("mean_uplink_mbps", "mean_uplink_mbps", "mean", 1.0),
    ("mean_nlos_distance_ratio_pct", "nlos_distance_ratio_pct", "mean", 1.0),
)

#: The paper's Table 1 (20 tests).
PAPER_TABLE1: dict[str, dict[str, float]] = {
    "baseline": {
        "total_distance_km": 6.1,
        "total_duration_s": 971.0,
        "mean_uplink_mbps": 14.8,
        "mean_nlos_distance_ratio_pct": 49.2,
    },
    "ecaaf": {
        "total_distance_km": 6.5,
        "total_duration_s": 755.0,
        "mean_uplink_mbps": 16.3,
        "mean_nlos_distance_ratio_pct": 27.3,
    },
    "globemap": {
        "total_distance_km": 6.4,
        "total_duration_s": 742.0,
        "mean_uplink_mbps": 16.4,
        "mean_nlos_distance_ratio_pct": 26.8,
    },
}
PAPER_TESTS = 20


@dataclass(frozen=True)
class Estimate:
    """A point estimate with its confidence interval (``None`` bounds when n < 2)."""

    value: float
    ci_low: float | None
    ci_high: float | None
    n: int

    def scaled(self, factor: float) -> Estimate:
        lo = None if self.ci_low is None else self.ci_low * factor
        hi = None if self.ci_high is None else self.ci_high * factor
        if factor < 0:
            lo, hi = hi, lo
        return Estimate(self.value * factor, lo, hi, self.n)

    def to_dict(self) -> dict[str, Any]:
        return {"value": self.value, "ci_low": self.ci_low, "ci_high": self.ci_high, "n": self.n}


def mean_interval(samples: Sequence[float] | np.ndarray, confidence: float = 0.95) -> Estimate:
    """Sample mean and its Student-t confidence interval."""
    x = np.asarray(samples, dtype=np.float64)
    n = int(x.size)
    if n == 0:
        raise ValueError("mean_interval needs at least one sample")
    mean = float(np.mean(x))
    if n < 2:
        return Estimate(mean, None, None, n)
    sem = float(np.std(x, ddof=1)) / math.sqrt(n)
    half = float(stats.t.ppf(0.5 + confidence / 2.0, n - 1)) * sem
    return Estimate(mean, mean - half, mean + half, n)


def paired_difference(
    a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray, confidence: float = 0.95
) -> Estimate:
    """Mean of a - b over paired samples, with its t-based CI."""
    a_, b_ = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a_.shape != b_.shape:
        raise ValueError(f"paired samples differ in size: {a_.shape} vs {b_.shape}")
    return mean_interval(a_ - b_, confidence)


def bootstrap_interval(
    samples: Sequence[float] | np.ndarray,
    rng: np.random.Generator,
    resamples: int = 9999,
    confidence: float = 0.95,
) -> Estimate:
    """Sample mean with a percentile-bootstrap CI (``scipy.stats.bootstrap``), drawn from ``rng``.

    Percentile rather than BCa: BCa's jackknife fails on constant samples, which small
    campaigns produce (e.g. the same distance for two strategies).
    """
    x = np.asarray(samples, dtype=np.float64)
    mean = float(np.mean(x))
    if x.size < 2 or np.ptp(x) == 0:
        return Estimate(mean, None if x.size < 2 else mean, None if x.size < 2 else mean, int(x.size))
    res = stats.bootstrap(
        (x,), np.mean, n_resamples=resamples, confidence_level=confidence, method="percentile", rng=rng
    )
    ci = res.confidence_interval
    return Estimate(mean, float(ci.low), float(ci.high), int(x.size))


def _column(records: Sequence[dict[str, MissionMetrics]], strategy: str, field: str) -> np.ndarray:
    return np.array([float(getattr(r[strategy], field)) for r in records], dtype=np.float64)


def _aggregate(values: np.ndarray, how: str, scale: float, confidence: float) -> Estimate:
    est = mean_interval(values, confidence)
    return est.scaled(scale * (len(values) if how == "sum" else 1.0))


def build_summary(
    records: Sequence[dict[str, MissionMetrics]],
    strategies: Sequence[str],
    reference: str = "baseline",
    confidence: float = 0.95,
    bootstrap_resamples: int = 0,
    rng: np.random.Generator | None = None,
) -> dict[str, Any]:
    """Table 1, paired differences and all per-metric means; ``records[i]`` = test i's metrics.

    With ``bootstrap_resamples > 0`` (and ``rng``), a ``table1_bootstrap`` block adds
    percentile-bootstrap CIs of the Table 1 columns, drawn in a fixed order from ``rng``.
    """
    if not records:
        raise ValueError("build_summary needs at least one test")
    table: dict[str, Any] = {}
    paired: dict[str, Any] = {}
    means: dict[str, Any] = {}
    for s in strategies:
        table[s] = {
            col: _aggregate(_column(records, s, f), how, k, confidence).to_dict()
            for col, f, how, k in TABLE1_COLUMNS
        }
        table[s]["arrived"] = int(sum(bool(r[s].arrived) for r in records))
        table[s]["missions_with_collisions"] = int(sum(r[s].collisions > 0 for r in records))
        for reason in DEFECT_END_REASONS:
            table[s][reason] = int(sum(r[s].end_reason == reason for r in records))
        means[s] = {f: mean_interval(_column(records, s, f), confidence).to_dict() for f in NUMERIC_METRICS}
        if reference in strategies and s != reference:
            paired[s] = {}
            for col, f, how, k in TABLE1_COLUMNS:
                diff = paired_difference(_column(records, s, f), _column(records, reference, f), confidence)
                paired[s][col] = diff.scaled(k * (len(records) if how == "sum" else 1.0)).to_dict()
    boot: dict[str, Any] = {}
    if bootstrap_resamples > 0:
        if rng is None:
            raise ValueError("bootstrap needs an rng (e.g. scenario.rng('campaign', 'bootstrap'))")
        for s in strategies:
            boot[s] = {}
            for col, f, how, k in TABLE1_COLUMNS:
                est = bootstrap_interval(_column(records, s, f), rng, bootstrap_resamples, confidence)
                boot[s][col] = est.scaled(k * (len(records) if how == "sum" else 1.0)).to_dict()
    out: dict[str, Any] = {
        "confidence": confidence,
        "tests": len(records),
        "strategies": list(strategies),
        "reference": reference if reference in strategies else None,
        "table1": table,
        "paired_vs_reference": paired,
        "metric_means": means,
        "paper": {"tests": PAPER_TESTS, "table1": PAPER_TABLE1},
    }
    if boot:
        out["table1_bootstrap"] = {"resamples": bootstrap_resamples, "method": "percentile", **boot}
    return out


def _num(x: float, digits: int) -> str:
    return f"{round(x, digits) + 0.0:.{digits}f}"  # + 0.0 turns a rounded -0.0 into 0.0


def _ci(e: dict[str, Any], digits: int) -> str:
    v = _num(e["value"], digits)
    if e["ci_low"] is None:
        return v
    return f"{v} [{_num(e['ci_low'], digits)}, {_num(e['ci_high'], digits)}]"


_LABELS = {
    "total_distance_km": ("distance km", 2),
    "total_duration_s": ("duration s", 0),
    "mean_uplink_mbps": ("uplink Mbit/s", 2),
    "mean_nlos_distance_ratio_pct": ("NLoS dist %", 1),
}


def format_table1(summary: dict[str, Any]) -> str:
    """Text table: our value [95 % CI] (paper value), then paired differences vs the reference."""
    cols = [c for c, *_ in TABLE1_COLUMNS]
    width = 30
    pct = round(100 * summary["confidence"])
    lines = [
        f"Table 1 over {summary['tests']} tests: value [{pct}% CI]  (paper, {PAPER_TESTS} tests)",
        f"{'strategy':10s} " + " ".join(f"{_LABELS[c][0]:>{width}s}" for c in cols) + "  arrived",
    ]
    for s in summary["strategies"]:
        row = summary["table1"][s]
        cells = []
        for c in cols:
            txt = _ci(row[c], _LABELS[c][1])
            paper = PAPER_TABLE1.get(s, {}).get(c)
            if paper is not None:
                txt += f" ({paper:g})"
            cells.append(f"{txt:>{width}s}")
        lines.append(f"{s:10s} " + " ".join(cells) + f"  {row['arrived']}/{summary['tests']}")
    for s in summary["strategies"]:
        hit = summary["table1"][s]["missions_with_collisions"]
        if hit:
            lines.append(f"WARNING: {s}: {hit} of {summary['tests']} missions collided with a building")
        for reason, what in DEFECT_END_REASONS.items():
            count = summary["table1"][s].get(reason, 0)
            if count:
                lines.append(f"WARNING: {s}: {count} of {summary['tests']} missions {what}")
    ref = summary["reference"]
    if summary["paired_vs_reference"]:
        lines.append(f"Paired difference vs {ref} (mean over tests, totals x n) [{pct}% CI]")
        for s, row in summary["paired_vs_reference"].items():
            cells = [f"{_ci(row[c], _LABELS[c][1]):>{width}s}" for c in cols]
            lines.append(f"{s:10s} " + " ".join(cells))
    return "\n".join(lines)


def build_safety_summary(
    records: Sequence[dict[str, Any]], strategies: Sequence[str], scenario: Scenario
) -> dict[str, Any]:
    """The safety figures of the campaign's records (``record["safety"][strategy]``, and the end
    reason from ``record["metrics"]``) per strategy: extremes over the missions, counts summed;
    per fault kind injected, survived, active steps, missions hit and of those arrived."""
    uav = scenario.uav
    per: dict[str, Any] = {}
    for s in strategies:
        figs = [MissionSafety.from_dict(r["safety"][s]) for r in records]
        ends = [r["metrics"][s]["end_reason"] for r in records]
        clear = [f.min_clearance_m for f in figs if f.min_clearance_m is not None]
        count = Counter(ends)
        faults: dict[str, Any] = {}
        for kind in FAULT_KINDS:
            hit = [(f.faults[kind], end) for f, end in zip(figs, ends, strict=True) if kind in f.faults]
            if not hit:
                continue
            faults[kind] = {
                "injected": sum(t.injected for t, _ in hit),
                "survived": sum(t.survived for t, _ in hit),
                "steps": sum(t.steps for t, _ in hit),
                "missions": sum(t.injected > 0 for t, _ in hit),
                "missions_arrived": sum(t.injected > 0 and end == "arrived" for t, end in hit),
            }
        per[s] = {
            "missions": len(figs),
            "end_reasons": {reason: count.get(reason, 0) for reason in END_REASONS},
            "min_clearance_m": min(clear) if clear else None,
            "min_altitude_m": min(f.min_altitude_m for f in figs),
            "max_altitude_m": max(f.max_altitude_m for f in figs),
            "altitude_violations": sum(f.altitude_violations for f in figs),
            "max_speed_excess_mps": max(f.max_speed_excess_mps for f in figs),
            "overspeed_steps": sum(f.overspeed_steps for f in figs),
            "collisions": sum(f.collisions for f in figs),
            "missions_with_violations": sum(f.violations > 0 for f in figs),
            "steps": sum(f.steps for f in figs),
            "steps_shifted": sum(f.steps_shifted for f in figs),
            "steps_brake": sum(f.steps_brake for f in figs),
            "steps_onboard": sum(f.steps_onboard for f in figs),
            "messages_lost": sum(f.messages_lost for f in figs),
            "edge_timeouts": sum(f.edge_timeouts for f in figs),
            "faults": faults,
        }
    return {
        "missions_per_strategy": len(records),
        "altitude_bounds_m": [uav.min_altitude_m, uav.max_altitude_m],
        "altitude_tol_m": ALTITUDE_TOL_M,
        "speed_tol_mps": SPEED_TOL_MPS,
        "faults_enabled": scenario.faults.enabled,
        "strategies": per,
    }


def safety_line(safety: dict[str, Any]) -> str:
    """One line over every mission of every strategy: the invariants' counts (collisions, rows
    outside the altitude bounds, steps above the speed limit in force), the extremes, the steps on
    each fallback, the faults injected and survived, the end reasons."""
    per = list(safety["strategies"].values())
    n = sum(f["missions"] for f in per)
    clear = [f["min_clearance_m"] for f in per if f["min_clearance_m"] is not None]
    ends: Counter[str] = Counter()
    for f in per:
        ends.update(f["end_reasons"])
    injected = sum(t["injected"] for f in per for t in f["faults"].values())
    survived = sum(t["survived"] for f in per for t in f["faults"].values())
    lo, hi = safety["altitude_bounds_m"]
    faults = f"; faults injected {injected}, survived {survived}" if safety["faults_enabled"] else ""
    return (
        f"Safety: {n} missions, {sum(f['collisions'] for f in per)} collisions, "
        f"{sum(f['altitude_violations'] for f in per)} rows outside [{lo:g}, {hi:g}] m "
        f"(altitude {_num(min(f['min_altitude_m'] for f in per), 2)}-"
        f"{_num(max(f['max_altitude_m'] for f in per), 2)} m), "
        f"{sum(f['overspeed_steps'] for f in per)} steps above the speed limit in force "
        f"(max |v| - limit {max(f['max_speed_excess_mps'] for f in per):.3g} m/s), min clearance "
        f"{_num(min(clear), 2) + ' m' if clear else '-'}; fallback steps: shifted "
        f"{sum(f['steps_shifted'] for f in per)}, brake {sum(f['steps_brake'] for f in per)}, onboard "
        f"{sum(f['steps_onboard'] for f in per)} of {sum(f['steps'] for f in per)}{faults}; ends: "
        + ", ".join(f"{k} {v}" for k, v in ends.items() if v)
    )


def format_safety(safety: dict[str, Any]) -> str:
    """The safety line (:func:`safety_line`), the safety table (one line per strategy) and, with
    faults enabled, the table of faults injected vs survived (module doc)."""
    lo, hi = safety["altitude_bounds_m"]
    per = safety["strategies"]
    lines = [
        safety_line(safety),
        f"Safety over {safety['missions_per_strategy']} missions per strategy (true city; altitude "
        f"bounds [{lo:g}, {hi:g}] m; speed limit in force + {safety['speed_tol_mps']:g} m/s)",
        f"{'strategy':10s} {'collisions':>10s} {'min clear m':>11s} {'altitude m':>13s} {'outside':>7s} "
        f"{'max v-limit m/s':>15s} {'above':>5s} {'shifted':>7s} {'brake':>6s} {'onboard':>7s} "
        f"{'of steps':>9s}  ends",
    ]
    for s, f in per.items():
        clear = "-" if f["min_clearance_m"] is None else _num(f["min_clearance_m"], 2)
        alt = f"{_num(f['min_altitude_m'], 2)}-{_num(f['max_altitude_m'], 2)}"
        ends = ", ".join(f"{k} {v}" for k, v in f["end_reasons"].items() if v)
        lines.append(
            f"{s:10s} {f['collisions']:>10d} {clear:>11s} {alt:>13s} {f['altitude_violations']:>7d} "
            f"{_num(f['max_speed_excess_mps'], 3):>15s} {f['overspeed_steps']:>5d} {f['steps_shifted']:>7d} "
            f"{f['steps_brake']:>6d} {f['steps_onboard']:>7d} {f['steps']:>9d}  {ends}"
        )
    if safety["faults_enabled"]:
        lines.extend(format_faults(safety))
    return "\n".join(lines)


def format_faults(safety: dict[str, Any]) -> list[str]:
    """Per fault kind and strategy: ``injected / survived (missions hit, of them arrived)``; then
    the feature messages lost to faults and the edge outages detected by the timeout."""
    per = safety["strategies"]
    width = 24
    lines = [
        "Faults injected / survived (missions hit, of them arrived)",
        f"{'fault':16s}" + "".join(f"{s:>{width}s}" for s in per),
    ]
    for kind in FAULT_KINDS:
        cells = []
        for f in per.values():
            t = f["faults"].get(kind)
            txt = (
                "0"
                if t is None
                else f"{t['injected']} / {t['survived']} ({t['missions']}, {t['missions_arrived']})"
            )
            cells.append(f"{txt:>{width}s}")
        lines.append(f"{kind:16s}" + "".join(cells))
    for key, label in (("messages_lost", "messages lost"), ("edge_timeouts", "edge timeouts")):
        lines.append(f"{label:16s}" + "".join(f"{f[key]:>{width}d}" for f in per.values()))
    return lines
