"""Field-window benchmark: the time-to-go field's wall time per replanning step against the city's area.

Issue 21 target: per-step cost independent of the area (field p95 <= 50 ms per replanning step
on the 2 x 2 km district). Cases: the default 400 m city (seed 0, the case study's problem) and
the 2 x 2 km district (7 BSs, a 1.5 km mission, the issue's scenario), each with the whole-area
field (``planning.field.window_m`` = 100 km) and with the default 400 m window; on the 400 m city
the window covers the area, so the two are the same field. Each case flies the Baseline
strategy (the Al-Hourani belief: no radio map to build, so the 2 km case fits the machine) for
the first :data:`SIM_S` simulated seconds with the mission loop itself (``Mission.step``), and
reports the field's wall time per replanning step (recomputed or reused, ``Plan.field_wall_s``:
fine field, coarse field when due, reachability fallbacks) as median / p95 / max, with the
cells of one fine field and of the coarse field and how often each was solved. The wall time of
a case is the whole partial mission (construction included). The cases run once each per
round, in rotating order.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from benchmarks.harness import BenchResult, compare, register

#: Simulated seconds per case: 120 replanning steps at the default 0.5 s period.
SIM_S = 60.0
#: The 2 x 2 km district of issue 21.
DISTRICT: dict[str, dict[str, float]] = {
    "area": {"size_x_m": 2000.0, "size_y_m": 2000.0},
    "stations": {"count": 7},
    "mission": {"start_dest_distance_m": 1500.0, "time_limit_s": 1800.0},
}
WHOLE_M = 100_000.0  # a window larger than any area: the whole-area field
FIELD_P95_TARGET_MS = 50.0


def _problem(district: bool, window_m: float | None) -> tuple[Any, Any, Any, Any]:
    """(scenario, city, start, goal): the case study's or the district's, with ``window_m``
    (None: the default)."""
    from ecaaf.config import scenario_from_dict
    from ecaaf.experiments.endpoints import mission_endpoints
    from ecaaf.world import build_city

    data: dict[str, Any] = {k: dict(v) for k, v in DISTRICT.items()} if district else {}
    if window_m is not None:
        data["planning"] = {"field": {"window_m": window_m}}
    sc = scenario_from_dict(data)
    city = build_city(sc)
    return (sc, city, *mission_endpoints(sc, city))


def _fly(district: bool, window_m: float | None, sim_s: float, out: dict[str, Any]) -> Any:
    """A callable flying the first ``sim_s`` s of the problem; it leaves the per-step field
    times and counts of its last run in ``out``."""
    from ecaaf.sim.mission import Mission

    def run() -> None:
        sc, city, start, goal = _problem(district, window_m)
        m = Mission(sc, city, start, goal, "baseline")
        replan, field_s = m.planner.replan, []

        def recorded(*a: Any, **k: Any) -> Any:
            plan = replan(*a, **k)
            field_s.append(plan.field_wall_s)
            return plan

        m.planner.replan = recorded  # type: ignore[method-assign]
        m.prepare_s = m.planner.prepare(m.belief, m.p)  # the pre-flight solve, as Mission.run
        for _ in range(math.ceil(sim_s / sc.mission.dt_s - 1e-9)):
            if m.step() is not None:
                break
        fields = m.planner.fields
        fld = m.planner.field
        out.update(
            field_ms=1e3 * np.asarray(field_s),
            fine_cells=0 if fld is None else int(np.prod(fld.grid.shape)),
            coarse_cells=int(np.prod(fields.coarse_grid.shape)) if fields.coarse_field is not None else 0,
            fine_solves=fields.field_recomputes,
            coarse_solves=fields.coarse_recomputes,
            sim_s=m.t_s,
        )

    return run


@register(
    "field-window",
    f"time-to-go field per replanning step, 400 m vs 2 x 2 km, whole area vs window ({SIM_S:g} s)",
)
def bench_field_window(repeats: int) -> BenchResult:
    stats: dict[str, dict[str, Any]] = {}
    cases_in = {}
    for label, district in (("400 m", False), ("2 km", True)):
        for mode, window_m in (("whole area", WHOLE_M), ("window 400 m", None)):
            name = f"{label}, {mode}"
            stats[name] = {}
            cases_in[name] = _fly(district, window_m, SIM_S, stats[name])
    cases = compare(cases_in, repeats=max(1, repeats), warmup=0)
    for c in cases:
        s = stats[c.name]
        ms = s["field_ms"]
        c.extra.update(
            field_median_ms=float(np.median(ms)),
            field_p95_ms=float(np.percentile(ms, 95)),
            field_max_ms=float(ms.max()),
            steps=int(ms.size),
            fine_cells=s["fine_cells"],
            coarse_cells=s["coarse_cells"],
            fine_solves=s["fine_solves"],
            coarse_solves=s["coarse_solves"],
        )
    windowed = [c for c in cases if c.name.startswith("2 km, window")]
    notes = {
        "sim_s_per_case": SIM_S,
        "strategy": "baseline",
        "field_p95_target_ms": FIELD_P95_TARGET_MS,
        "field_p95_target_met_2km_window": bool(windowed)
        and windowed[0].extra["field_p95_ms"] <= FIELD_P95_TARGET_MS,
    }
    return BenchResult("field-window", "time-to-go field per replanning step against the area", cases, notes)
