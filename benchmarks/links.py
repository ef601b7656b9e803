"""Link-model benchmark: what the paper's link models cost per mission step, beside v1's.

Issue 18's target: the new link models cost <= 10 % of a mission's wall time. Whole missions
flown with another model take other paths, so the models are timed on one fixed path instead:
the case study's Baseline mission (default models) is flown once, and its trace's positions and
link states are replayed through

- ``truth-isotropic`` / ``truth-aimed``: the true link of step 1 (:class:`~ecaaf.sim.truth.TrueChannel`
  with ``uav.antenna`` isotropic, v1's default, and aimed at the serving BS, today's);
- ``tables-isotropic`` / ``tables-aimed``: the true-map radio map of every BS (GlobeMap's, built
  once per mission; the aimed antenna's tables hold every BS's gain through the serving beam);
- ``offload-threshold`` / ``offload-fading``: the offloading decision of step 2
  (:meth:`~ecaaf.offload.model.OffloadModel.decide` with the hard SINR threshold, v1's default,
  and the fading delivery model, today's).

Each per-step case reports its cost per step and its share of the reference mission's wall time
per step (the Baseline mission's wall time / its steps, measured in the same run); the extra cost
of a model is its share minus v1's. The once-per-mission table build is reported as its share of
the reference mission's whole wall time.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from benchmarks.harness import BenchResult, compare, register

TARGET_EXTRA_SHARE = 0.10


@register("links", "per-step cost of the aimed UAV antenna and the fading delivery beside v1's models")
def bench_links(repeats: int) -> BenchResult:
    from ecaaf.config import load_scenario
    from ecaaf.experiments.endpoints import mission_endpoints
    from ecaaf.mapping.explored import ExploredMap
    from ecaaf.mapping.radiomap import RadioMap, comm_link_model
    from ecaaf.offload.model import OffloadModel
    from ecaaf.sim.mission import Mission
    from ecaaf.sim.truth import TrueChannel
    from ecaaf.world import build_city

    base = load_scenario()
    city = build_city(base)
    start, goal = mission_endpoints(base, city)
    mission = Mission(base, city, start, goal, "baseline")
    t0 = time.perf_counter()
    result = mission.run()
    mission_wall_s = time.perf_counter() - t0
    cols = result.trace.columns
    steps = len(result.trace)
    per_step_s = mission_wall_s / steps
    points = np.stack([cols["x_m"], cols["y_m"], cols["z_m"]], axis=1)
    uplink, downlink, sinr = cols["uplink_bps"], cols["downlink_bps"], cols["downlink_sinr_db"]
    los = cols["true_state"] == 0

    def scenario(**sections: dict[str, Any]) -> Any:
        return base.model_copy(update={k: getattr(base, k).model_copy(update=v) for k, v in sections.items()})

    def truth_case(antenna: str) -> Callable[[], Any]:
        sc = scenario(uav={"antenna": antenna})
        truth = TrueChannel(sc, city, mission.serving, sc.rng("truth", "shadowing", "bench"))

        def run() -> Any:
            for p in points:
                truth.link(p)

        return run

    true_map = ExploredMap.from_truth(city.heights_m, city.cell_m)
    bs_xyz = np.stack([b.position_m for b in city.stations])

    def tables_case(antenna: str) -> Callable[[], Any]:
        sc = scenario(uav={"antenna": antenna})
        link = comm_link_model(sc, aim_xyz=bs_xyz[mission.serving])

        def run() -> Any:
            RadioMap.build(true_map, city.stations, sc, link=link)

        return run

    def offload_case(model: str) -> Callable[[], Any]:
        sc = scenario(offload={"downlink_model": model})
        off = OffloadModel(sc.vision, sc.offload, sc.uav, radio=sc.radio)

        def run() -> Any:
            for k in range(steps):
                off.decide(float(uplink[k]), float(downlink[k]), float(sinr[k]), 4.0e5, los=bool(los[k]))

        return run

    cases = compare(
        {
            "truth-isotropic": truth_case("isotropic"),
            "truth-aimed": truth_case("aimed"),
            "tables-isotropic": tables_case("isotropic"),
            "tables-aimed": tables_case("aimed"),
            "offload-threshold": offload_case("threshold"),
            "offload-fading": offload_case("fading"),
        },
        repeats=repeats,
    )
    by_name = {c.name: c for c in cases}
    for c in cases:
        if c.name.startswith("tables-"):
            c.extra["share_of_mission"] = c.median_s / mission_wall_s
            continue
        c.extra["us_per_step"] = 1e6 * c.median_s / steps
        c.extra["share_of_step"] = c.median_s / steps / per_step_s
    extra = {
        "aimed_antenna": by_name["truth-aimed"].extra["share_of_step"]
        - by_name["truth-isotropic"].extra["share_of_step"],
        "fading_delivery": by_name["offload-fading"].extra["share_of_step"]
        - by_name["offload-threshold"].extra["share_of_step"],
        "aimed_tables": by_name["tables-aimed"].extra["share_of_mission"]
        - by_name["tables-isotropic"].extra["share_of_mission"],
    }
    return BenchResult(
        "links",
        f"per-step link models on the case study's Baseline path ({steps} steps)",
        cases,
        {
            "mission_wall_s": mission_wall_s,
            "mission_ms_per_step": 1e3 * per_step_s,
            "extra_share_of_mission": extra,
            "target_extra_share": TARGET_EXTRA_SHARE,
            "met": all(v <= TARGET_EXTRA_SHARE for v in extra.values()),
        },
    )
