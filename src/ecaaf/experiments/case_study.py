"""The paper's case study (Sec. V-A, Fig. 3 and Fig. 5): one city, one start/destination pair
320 m apart, the configured strategies (Baseline, ECAAF, GlobeMap) flying the same mission.

Outputs in ``out_dir``: ``metrics.json`` (per-strategy metrics, end reasons, solver statistics,
the resolved config, seed and package version), ``trajectories.png`` (Fig. 3),
``radiomap.png`` (ECAAF's final radio map beside the true one, Fig. 5, when ECAAF flew),
``timing.json`` (wall-clock statistics) and one trace per strategy (``trace_<name>.csv``, or
``.parquet`` when asked for). Every file is written atomically; ``metrics.json`` last, so its
presence means the case study finished.

Map reuse (paper Sec. VI, ``docs/map-reuse.md``): with ``save_maps`` each strategy's map state at
its mission's end is written as ``map_<name>.npz`` (:mod:`ecaaf.mapping.mapfile`); with
``prior_maps`` each strategy starts from its given map. With either, ``metrics.json`` gains a
``map_reuse`` entry (per strategy: the mapping frames offloaded, processed onboard and not
captured over known space, and the map it started from); with neither it is what it always was.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ecaaf import __version__
from ecaaf.comm.csi import CsiLosInference
from ecaaf.config import Scenario, load_scenario
from ecaaf.errors import InputError
from ecaaf.experiments.endpoints import mission_endpoints
from ecaaf.io import atomic_write_text
from ecaaf.logs import announce_compilation
from ecaaf.mapping.mapfile import MapState
from ecaaf.sim.metrics import MissionMetrics, compute_metrics
from ecaaf.sim.mission import Mission
from ecaaf.sim.trace import MissionResult, TraceFormat, check_trace_format, write_trace
from ecaaf.world import build_city
from ecaaf.world.city import City

log = logging.getLogger(__name__)

#: The paper's example (Sec. V-B): distance m, duration s, average uplink Mbit/s.
PAPER_EXAMPLE = {
    "baseline": (373.0, 74.5, 13.6),
    "ecaaf": (402.0, 48.3, 16.7),
    "globemap": (397.0, 46.8, 16.8),
}


@dataclass(eq=False)
class CaseStudy:
    """One case study: the city, the endpoints, and per strategy its mission, result, metrics
    and wall time (s); ``written`` lists the files :func:`run_case_study` wrote (if any)."""

    scenario: Scenario
    city: City
    start_m: NDArray[np.float64]
    destination_m: NDArray[np.float64]
    missions: dict[str, Mission]
    results: dict[str, MissionResult]
    metrics: dict[str, MissionMetrics]
    wall_s: dict[str, float]
    _csi: dict[str, Any] | None = None
    written: list[Path] = field(default_factory=list)
    prior_maps: dict[str, MapState] | None = None  # the map each strategy started from (map reuse)
    save_maps: bool = False  # write map_<name>.npz (map reuse)

    @property
    def reuse(self) -> bool:
        """Map reuse was asked for (a prior map or saved maps)."""
        return self.prior_maps is not None or self.save_maps

    def map_reuse(self) -> dict[str, Any]:
        """Per strategy: its mapping frames and the map it started from (``metrics.json``)."""
        return {
            name: {
                "frames": m.frames.to_dict(),
                "prior_map": None if m.prior_map is None else m.prior_map.strategy,
            }
            for name, m in self.missions.items()
        }

    @property
    def serving_bs(self) -> int:
        """The serving BS at take-off (with handover the trace's ``serving_bs`` gives each row's)."""
        return next(iter(self.missions.values())).initial_serving

    def table(self) -> str:
        head = f"{'strategy':10s} {'distance':>10s} {'duration':>10s} {'uplink':>12s} {'NLoS dist':>10s} {'local':>7s}  end"
        lines = [head, "-" * len(head)]
        for name, m in self.metrics.items():
            lines.append(
                f"{name:10s} {m.distance_m:8.1f} m {m.duration_s:8.1f} s {m.mean_uplink_mbps:7.2f} Mbit/s "
                f"{m.nlos_distance_ratio_pct:8.1f} % {m.local_mode_share_pct:5.1f} %  {self.results[name].end_reason}"
            )
        c = self.csi_summary()
        e = c["expected"]
        said = sum(t["missed_los"] + t["false_los"] for t in c["missions"].values())
        total = sum(t["los_reports"] + t["nlos_reports"] for t in c["missions"].values())
        lines.append(
            f"CSI (N = {c['samples']}, K threshold {c['k_threshold_db']:g} dB, LoS K {c['los_rician_k_db']:g} dB): "
            f"expected P(NLoS | LoS) {100 * e['miss_los_rate']:.2f} %, P(LoS | NLoS) {100 * e['false_los_rate']:.2f} %;"
            f" in the missions {said} of {total} verdicts wrong"
        )
        if self.reuse:
            lines.append(
                "mapping frames (offloaded / onboard / not captured over known space): "
                + "; ".join(
                    f"{n} {m.frames.edge} / {m.frames.local} / {m.frames.skipped_known}"
                    + ("" if m.prior_map is None else f" (from the {m.prior_map.strategy} map)")
                    for n, m in self.missions.items()
                )
            )
        lines.append(
            "paper (Sec. V-B example): "
            + "; ".join(
                f"{k} {d:.0f} m / {t:.1f} s / {c:.1f} Mbit/s" for k, (d, t, c) in PAPER_EXAMPLE.items()
            )
        )
        return "\n".join(lines)

    def csi_summary(self) -> dict[str, Any]:
        """The CSI classifier's settings, its expected error rates (exact |h|^2 distributions,
        :meth:`CsiLosInference.expected_error_rates`, a stream of its own) and each mission's
        realised verdicts (paper Sec. IV-A; issue 3.4: "configurable and reported")."""
        if self._csi is None:
            sc = self.scenario
            clf = CsiLosInference(sc.csi, sc.radio.los_rician_k_db)
            rates = clf.expected_error_rates(sc.rng("csi", "expected_error_rates"))
            self._csi = {
                "samples": sc.csi.samples,
                "k_threshold_db": sc.csi.k_threshold_db,
                "los_rician_k_db": sc.radio.los_rician_k_db,
                "expected": {
                    "miss_los_rate": rates.miss_los,
                    "false_los_rate": rates.false_los,
                    "trials": rates.trials,
                },
                "missions": {name: m.csi_tally.to_dict() for name, m in self.missions.items()},
            }
        return self._csi

    def timing(self) -> dict[str, Any]:
        """Wall-clock statistics: MPC solve and time-to-go field times per replanning step (issue
        5's targets), the missions' real-time factors (issue 6's)."""
        out: dict[str, Any] = {}
        for name, r in self.results.items():
            t = np.asarray(r.solver.solve_times_s)
            f = np.asarray(r.solver.field_times_s)
            out[name] = {
                "solves": int(t.size),
                "median_solve_s": float(np.median(t)) if t.size else None,
                "p95_solve_s": float(np.percentile(t, 95)) if t.size else None,
                "median_field_s": float(np.median(f)) if f.size else None,
                "p95_field_s": float(np.percentile(f, 95)) if f.size else None,
                "max_field_s": float(f.max()) if f.size else None,
                "prepare_field_s": float(r.solver.prepare_field_s),  # pre-flight, not a replanning step
                "mission_wall_s": self.wall_s.get(name),
                "real_time_factor": self.metrics[name].duration_s / self.wall_s[name]
                if self.wall_s.get(name)
                else None,
            }
        return out

    def to_json(self) -> str:
        doc: dict[str, Any] = {
            "ecaaf_version": __version__,
            "seed": self.scenario.seed,
            "scenario": self.scenario.model_dump(mode="json"),
            "start_m": [float(v) for v in self.start_m],
            "destination_m": [float(v) for v in self.destination_m],
            "serving_bs": self.serving_bs,
            "csi": self.csi_summary(),
            "strategies": {
                name: {
                    "metrics": self.metrics[name].to_dict(),
                    "end_reason": r.end_reason,
                    "reason_text": r.reason_text,
                    "solver": {
                        "solves": len(r.solver.solve_times_s),
                        "iterations_total": int(sum(r.solver.iterations)),
                        "fallback_shifted": r.solver.fallback_shifted_count,
                        "fallback_brake": r.solver.fallback_brake_count,
                    },
                }
                for name, r in self.results.items()
            },
        }
        if self.reuse:
            doc["map_reuse"] = self.map_reuse()
        return json.dumps(doc, indent=2, sort_keys=True, allow_nan=False)


def run_case_study(
    scenario: Scenario | None = None,
    out_dir: str | Path | None = None,
    *,
    city: City | None = None,
    trace_format: TraceFormat | str = "csv",
    prior_maps: dict[str, MapState] | None = None,
    save_maps: bool = False,
) -> CaseStudy:
    """Fly the configured strategies (default Baseline, ECAAF, GlobeMap) through one city between
    one start/destination pair (paper Sec. V-A), and optionally write the outputs.

    Args:
        scenario: the scenario; None = the built-in defaults (the paper's case study, seed 0:
            400 x 400 m, start and destination 320 m apart).
        out_dir: when given, the outputs listed in the module docstring are written there
            (:func:`write_case_study`) and listed in the result's ``written``; checked before
            any mission flies.
        city: the true city; None = :func:`ecaaf.world.build_city` of the scenario.
        trace_format: ``"csv"`` (default) or ``"parquet"`` (needs pyarrow; checked first).
        prior_maps: per strategy the map state it starts from (map reuse; every strategy of
            ``mission.strategies`` must have one); checked against the city before any flies.
        save_maps: write each strategy's final map state as ``map_<name>.npz`` (needs
            ``out_dir``).

    Returns:
        The :class:`CaseStudy`: per strategy the mission result (trace), its
        :class:`~ecaaf.sim.metrics.MissionMetrics` (distances m, durations s, uplink Mbit/s) and
        its wall time (s). ``table()`` formats the paper's comparison.
    """
    fmt = check_trace_format(trace_format)
    if out_dir is not None:
        check_out_dir(Path(out_dir))
    elif save_maps:
        raise InputError("save_maps needs an output directory")
    scenario = load_scenario() if scenario is None else scenario
    if prior_maps is not None:
        missing = [n for n in scenario.mission.strategies if n not in prior_maps]
        if missing:
            raise InputError(f"no saved map for strategy {missing[0]!r}")
    announce_compilation()
    log.info("case study, seed %d: building the city", scenario.seed)
    cs = _fly_case_study(scenario, build_city(scenario) if city is None else city, prior_maps)
    cs.prior_maps, cs.save_maps = prior_maps, save_maps
    if out_dir is not None:
        cs.written = write_case_study(cs, Path(out_dir), trace_format=fmt)
    return cs


def _fly_case_study(
    scenario: Scenario, city: City, prior_maps: dict[str, MapState] | None = None
) -> CaseStudy:
    start, goal = mission_endpoints(scenario, city)
    log.info(
        "start (%.0f, %.0f, %.0f) m, destination (%.0f, %.0f, %.0f) m, %.0f m apart; preparing %s",
        *start,
        *goal,
        float(np.linalg.norm(goal[:2] - start[:2])),
        ", ".join(scenario.mission.strategies),
    )
    missions = {
        name: Mission(scenario, city, start, goal, name)
        if prior_maps is None
        else Mission(scenario, city, start, goal, name, prior_maps[name])
        for name in scenario.mission.strategies
    }
    results: dict[str, MissionResult] = {}
    wall: dict[str, float] = {}
    for name, m in missions.items():
        log.info(
            "%s: flying (serving BS%d, time limit %.0f s)", name, m.serving, scenario.mission.time_limit_s
        )
        t0 = time.perf_counter()
        results[name] = m.run()
        wall[name] = time.perf_counter() - t0
        flown = m.t_s
        log.info(
            "%s: %s after %.1f s flown, %.1f s wall (%.1fx real time)",
            name,
            results[name].end_reason,
            flown,
            wall[name],
            flown / max(wall[name], 1e-9),
        )
    metrics = {name: compute_metrics(r, city) for name, r in results.items()}
    return CaseStudy(scenario, city, start, goal, missions, results, metrics, wall)


def map_file_name(strategy: str) -> str:
    """The file a case study saves a strategy's map state in (``--save-maps``)."""
    return f"map_{strategy}.npz"


def load_prior_maps(path: Path, strategies: Sequence[str]) -> dict[str, MapState]:
    """The maps ``--map PATH`` names, per strategy: a map file (every strategy starts from it)
    or a directory of ``map_<strategy>.npz`` files (a ``--save-maps`` case study's)."""
    if path.is_dir():
        return {n: MapState.load(path / map_file_name(n)) for n in strategies}
    state = MapState.load(path)
    return dict.fromkeys(strategies, state)


def check_out_dir(out_dir: Path) -> None:
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"output directory {out_dir} is a file")


def write_case_study(cs: CaseStudy, out_dir: Path, trace_format: TraceFormat | str = "csv") -> list[Path]:
    """Write the case study's outputs (module docstring) to ``out_dir``; returns their paths."""
    from ecaaf.plots.trajectories import save_trajectories_png

    fmt = check_trace_format(trace_format)
    check_out_dir(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = [write_trace(r.trace, out_dir / f"trace_{name}.{fmt}", fmt) for name, r in cs.results.items()]
    if cs.save_maps:
        for name, m in cs.missions.items():
            path = out_dir / map_file_name(name)
            m.map_state().save(path)
            written.append(path)
    png = out_dir / "trajectories.png"
    save_trajectories_png(
        cs.city,
        {n: r.trace for n, r in cs.results.items()},
        cs.serving_bs,
        png,
        cs.start_m,
        cs.destination_m,
        title=f"ecaaf case study, seed {cs.scenario.seed}: the same mission flown by each strategy",
        summaries=cs.metrics,
    )
    written.append(png)
    ecaaf = cs.missions.get("ecaaf")
    belief = getattr(getattr(ecaaf, "strategy", None), "radio_map", None)
    if ecaaf is not None and belief is not None:
        from ecaaf.mapping.explored import ExploredMap
        from ecaaf.mapping.radiomap import RadioMap
        from ecaaf.plots.city import save_figure
        from ecaaf.plots.radiomap import belief_vs_truth_figure

        truth = RadioMap.build(
            ExploredMap.from_truth(cs.city.heights_m, cs.city.cell_m), cs.city.stations, cs.scenario
        )
        tr = cs.results["ecaaf"].trace
        z = float(np.clip(np.median(tr["z_m"]), truth.z_m[0], truth.z_m[-1]))
        z = float(truth.z_m[np.argmin(np.abs(truth.z_m - z))])
        fig = belief_vs_truth_figure(
            ecaaf.explored,
            belief.radio_map,
            truth,
            ecaaf.serving,
            z,
            np.stack([tr["x_m"], tr["y_m"]], axis=1),
            who="ECAAF",
        )
        rm_png = out_dir / "radiomap.png"
        save_figure(fig, rm_png)
        written.append(rm_png)
    timing = out_dir / "timing.json"  # wall-clock: varies run to run, unlike metrics.json
    atomic_write_text(timing, json.dumps(cs.timing(), indent=2, sort_keys=True))
    written.append(timing)
    metrics = out_dir / "metrics.json"
    atomic_write_text(metrics, cs.to_json())
    written.append(metrics)
    return written


def write_animations(cs: CaseStudy, out_dir: Path, fmt: str) -> list[Path]:
    """One animation per strategy, ``mission_<strategy>.<fmt>`` (``"gif"``, or ``"mp4"`` with
    ffmpeg on PATH): the path so far, blue LoS / red NLoS to the serving BS."""
    from ecaaf.plots.animation import check_animation_format, save_mission_animation

    check_animation_format(fmt)
    return [
        save_mission_animation(
            cs.city,
            r.trace,
            cs.serving_bs,
            out_dir / f"mission_{name}.{fmt}",
            cs.start_m,
            cs.destination_m,
            name,
        )
        for name, r in cs.results.items()
    ]
