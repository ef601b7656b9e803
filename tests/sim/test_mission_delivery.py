"""The mission's downlink delivery: with the fading model the mode column follows the delivery
probability, each feature message's fate is drawn from its own seeded stream and the delivered
share matches the closed form; with the threshold model that stream is never drawn."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from ecaaf.config import Scenario, scenario_from_dict
from ecaaf.experiments.endpoints import mission_endpoints
from ecaaf.offload.model import ModeDecision, OffloadModel
from ecaaf.sim.mission import Mission
from ecaaf.sim.trace import ProcessingMode
from ecaaf.world import build_city


def short_scenario(model: str, seed: int = 1) -> Scenario:
    """A 200 x 200 m city, a 110 m mission of at most 40 s with v1's link budget (isotropic UAV
    antenna, 1.08 MHz uplink), whose weaker downlink and faster uplink put both of Baseline's
    modes in play (on seed 3's route, see ``fading_run``)."""
    return scenario_from_dict(
        {
            "seed": seed,
            "area": {"size_x_m": 200.0, "size_y_m": 200.0},
            "mission": {"start_dest_distance_m": 110.0, "time_limit_s": 40.0},
            "offload": {"downlink_model": model},
            "uav": {"antenna": "isotropic"},
            "radio": {"uplink_bandwidth_hz": 1.08e6},
        }
    )


class Recorder:
    """Wraps a mission's offloading model: every decision and every message's fate."""

    def __init__(self, model: OffloadModel) -> None:
        self.model = model
        self.decisions: list[tuple[tuple[Any, ...], bool | None, ModeDecision]] = []
        self.messages: list[tuple[float, float, bool | None, float | None]] = []
        decide, latency = model.decide, model.message_latency_s

        def rec_decide(*args: Any, los: bool | None = None) -> ModeDecision:
            d = decide(*args, los=los)
            self.decisions.append((args, los, d))
            return d

        def rec_latency(rng: np.random.Generator, *args: Any, los: bool | None = None) -> float | None:
            lat = latency(rng, *args, los=los)
            self.messages.append((float(args[2]), float(args[3]), los, lat))
            return lat

        model.decide = rec_decide  # type: ignore[method-assign]
        model.message_latency_s = rec_latency  # type: ignore[method-assign]


@pytest.fixture(scope="module")
def fading_run() -> tuple[Scenario, Mission, Recorder]:
    # Seed 3: a route on which both modes occur (193 edge / 79 onboard rows; seed 1's
    # route has stayed at the edge since the field's descents take Heun steps).
    s = short_scenario("fading", seed=3)
    city = build_city(s)
    start, goal = mission_endpoints(s, city)
    m = Mission(s, city, start, goal, "baseline")
    rec = Recorder(m.offload)
    m.result = m.run()  # type: ignore[attr-defined]
    return s, m, rec


def test_fading_mission_runs_and_its_modes_follow_the_delivery_probability(fading_run) -> None:
    s, m, rec = fading_run
    tr = m.result.trace
    assert m.result.end_reason in ("arrived", "time_limit")
    modes = tr["mode"]
    assert len(rec.decisions) == len(modes)  # one decision per row (the last closes the trace)
    used = {int(x) for x in np.unique(modes)}
    assert used == {ProcessingMode.EDGE, ProcessingMode.LOCAL}, f"the route must mix both modes, used {used}"
    delivery = m.offload.delivery
    assert delivery is not None
    probs, edge = [], []
    for (args, los, d), mode in zip(rec.decisions, modes, strict=True):
        uplink, _, sinr, bits = args
        assert los is not None  # the mission passes the serving link's true state
        bits = bits if bits > 0 else s.offload.predicted_message_bits  # before the first message
        _, prob, _, busy = delivery.stats_one(sinr, bits, los)
        rate = prob / (s.vision.frame_bits / uplink + s.offload.edge_processing_s + busy)
        assert (d.mode == "edge") == (rate > m.offload.local.update_rate_hz)
        assert (mode == ProcessingMode.EDGE) == (d.mode == "edge")
        assert d.update_rate_hz == pytest.approx(max(rate, m.offload.local.update_rate_hz), rel=1e-12)
        probs.append(prob)
        edge.append(d.mode == "edge")
    probs_a, edge_a = np.array(probs), np.array(edge)
    assert probs_a[edge_a].mean() > probs_a[~edge_a].mean()
    # the speed limit in force is the offloading model's, as with the threshold model
    expect = np.minimum(s.uav.max_speed_mps, tr["update_rate_hz"] / s.vision.frames_per_m)
    assert np.allclose(tr["speed_limit_mps"], expect)


def test_delivered_share_of_the_mission_matches_the_closed_form(fading_run) -> None:
    _, m, rec = fading_run
    delivery = m.offload.delivery
    assert delivery is not None and len(rec.messages) >= 20
    p = np.array([float(delivery.stats(sinr, bits, los).probability) for sinr, bits, los, _ in rec.messages])
    delivered = np.array([lat is not None for *_, lat in rec.messages])
    # a sum of independent Bernoulli(p_i): mean sum p_i, variance sum p_i (1 - p_i)
    assert abs(delivered.sum() - p.sum()) <= 4 * math.sqrt(np.sum(p * (1 - p))) + 1
    lat = np.array([x for *_, x in rec.messages if x is not None])
    n = delivery.attempts
    assert np.all(lat > 0) and np.all(lat <= 1e6 / 1e5 + n * delivery.slot_s)


def test_fading_mission_is_deterministic_from_the_seed(fading_run) -> None:
    s, m, _ = fading_run
    city = build_city(s)
    start, goal = mission_endpoints(s, city)
    again = Mission(s, city, start, goal, "baseline").run().trace
    first = m.result.trace
    for col in ("mode", "x_m", "y_m", "z_m", "update_rate_hz", "coverage"):
        assert np.array_equal(again[col], first[col]), col


def test_threshold_mission_never_draws_the_delivery_stream() -> None:
    s = scenario_from_dict(
        {
            "seed": 1,
            "area": {"size_x_m": 200.0, "size_y_m": 200.0},
            "mission": {"start_dest_distance_m": 110.0, "time_limit_s": 15.0},
            "offload": {"downlink_model": "threshold"},
        }
    )
    city = build_city(s)
    start, goal = mission_endpoints(s, city)
    m = Mission(s, city, start, goal, "baseline")
    fresh = s.rng("offload", "delivery", "baseline").bit_generator.state
    m.run()
    assert m.offload.delivery is None
    assert m._delivery_rng.bit_generator.state == fresh
