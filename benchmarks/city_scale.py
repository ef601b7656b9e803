"""City-scale benchmark (issue 21): does a step's cost follow the flight or the city's area?

Cases, per strategy (Baseline, ECAAF, GlobeMap), side by side in one run: the first
:data:`SIM_S` simulated seconds of the case study's mission (400 m, 3 BSs, one serving BS) and
of the district's (``examples/scenarios/district-2km.toml``: 2 x 2 km, 7 BSs, 1.5 km missions,
A3 handover), each from the mission's construction (radio maps, the pre-flight field) to the
cut. The flight is cut, not flown whole: a 1.5 km mission takes minutes of wall time per
strategy at today's cost, and the question is the cost per simulated second, which the first
seconds (the construction and the first full-area solves weigh on few steps) bound from above.

Reported per case: the real-time factor (simulated s per wall s) over the flown part, the
construction's wall time, the time-to-go field's median and p95 per replanning step, and for
the district case the ratio of its cost per simulated second to the 400 m city's (target
<= 1.5: the cost follows the flight, not the area). Per city, the peak RSS (``VmHWM``) of a
fresh spawned process that builds the problem and flies the three cut missions. Targets of the
issue at 2 km: real-time factor >= 20 per strategy, field p95 <= 50 ms, peak RSS <= 2 GiB.

The first run in a fresh checkout compiles the numba kernels; run any mission first (the
``mission`` benchmark, or a case study) so the timings do not include it.
"""

from __future__ import annotations

import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.harness import BenchResult, compare, register
from ecaaf.experiments.campaign_worker import worker_peak_rss_mib

#: Simulated seconds flown per case (the mission's time limit).
SIM_S = 20.0
STRATEGIES = ("baseline", "ecaaf", "globemap")
DISTRICT = Path(__file__).resolve().parent.parent / "examples" / "scenarios" / "district-2km.toml"
RTF_TARGET = 20.0
FIELD_P95_TARGET_S = 0.050
RSS_TARGET_MIB = 2048.0
COST_RATIO_TARGET = 1.5


def _problem(city_name: str) -> tuple[Any, Any, Any, Any]:
    """(scenario cut at :data:`SIM_S`, city, start, destination) of the 400 m case study or the
    district (seed 0)."""
    from ecaaf.config import load_scenario
    from ecaaf.experiments.endpoints import mission_endpoints
    from ecaaf.world import build_city

    sc = load_scenario(DISTRICT) if city_name == "district-2km" else load_scenario()
    city = build_city(sc)
    start, goal = mission_endpoints(sc, city)
    # The time limit shapes neither the city nor the endpoints.
    sc = sc.model_copy(update={"mission": sc.mission.model_copy(update={"time_limit_s": SIM_S})})
    return sc, city, start, goal


def _peak_rss_worker(city_name: str) -> tuple[float, float]:
    """In a fresh process: peak RSS (MiB) after building the problem, and after the missions."""
    from ecaaf.sim.mission import Mission

    sc, city, start, goal = _problem(city_name)
    after_setup = worker_peak_rss_mib()
    for name in STRATEGIES:
        Mission(sc, city, start, goal, name).run()
    return after_setup, worker_peak_rss_mib()


@register(
    "city-scale",
    f"first {SIM_S:g} s of the 400 m case study and of a 2 x 2 km, 7-BS district: RTF, field time, memory",
)
def bench_city_scale(repeats: int) -> BenchResult:
    from ecaaf.sim.mission import Mission

    problems = {name: _problem(name) for name in ("case-study-400m", "district-2km")}
    last: dict[str, dict[str, float]] = {}

    def fly(city_name: str, strategy: str) -> Any:
        sc, city, start, goal = problems[city_name]

        def run() -> Any:
            t0 = time.perf_counter()
            m = Mission(sc, city, start, goal, strategy)
            built = time.perf_counter()
            r = m.run()
            end = time.perf_counter()
            f = np.asarray(r.solver.field_times_s)
            last[f"{city_name}/{strategy}"] = {
                "sim_s": m.t_s,
                "setup_s": built - t0,
                "run_s": end - built,
                "field_median_ms": 1e3 * float(np.median(f)) if f.size else float("nan"),
                "field_p95_ms": 1e3 * float(np.percentile(f, 95)) if f.size else float("nan"),
            }
            return r

        return run

    cases = compare(
        {f"{c}/{s}": fly(c, s) for c in problems for s in STRATEGIES},
        repeats=max(1, min(repeats, 3)),  # a district case takes minutes: at most 3 rounds
        warmup=0,
    )
    by_name = {c.name: c for c in cases}
    for c in cases:
        info = last[c.name]
        c.extra.update(info)
        c.extra["rtf"] = info["sim_s"] / max(c.median_s, 1e-12)
        c.extra["rtf_flight"] = info["sim_s"] / max(info["run_s"], 1e-12)
    ratios = {}
    for s in STRATEGIES:
        small, big = by_name[f"case-study-400m/{s}"], by_name[f"district-2km/{s}"]
        per_sim = [c.median_s / max(float(c.extra["sim_s"]), 1e-12) for c in (small, big)]
        ratios[s] = per_sim[1] / per_sim[0]
        big.extra["cost_per_sim_s_vs_400m"] = ratios[s]
    rss: dict[str, tuple[float, float]] = {}
    for city_name in problems:
        with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
            rss[city_name] = pool.submit(_peak_rss_worker, city_name).result()
    district = [by_name[f"district-2km/{s}"] for s in STRATEGIES]
    notes: dict[str, Any] = {
        "sim_s_per_mission": SIM_S,
        "district_scenario": str(DISTRICT.relative_to(DISTRICT.parents[2])),
        "peak_rss_400m_mib": rss["case-study-400m"][1],
        "peak_rss_district_after_setup_mib": rss["district-2km"][0],
        "peak_rss_district_mib": rss["district-2km"][1],
        "rss_target_mib": RSS_TARGET_MIB,
        "rss_target_met": rss["district-2km"][1] <= RSS_TARGET_MIB,
        "rtf_target": RTF_TARGET,
        "rtf_target_met": all(c.extra["rtf"] >= RTF_TARGET for c in district),
        "field_p95_target_ms": 1e3 * FIELD_P95_TARGET_S,
        "field_p95_target_met": all(c.extra["field_p95_ms"] <= 1e3 * FIELD_P95_TARGET_S for c in district),
        "cost_ratio_target": COST_RATIO_TARGET,
        "cost_ratio_target_met": all(r <= COST_RATIO_TARGET for r in ratios.values()),
    }
    return BenchResult(
        "city-scale",
        f"first {SIM_S:g} s simulated, 400 m vs 2 x 2 km: cost per simulated second",
        cases,
        notes,
    )
