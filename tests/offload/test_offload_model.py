"""Offloading model against hand calculations (paper Sec. IV-B and V)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ecaaf.config import OffloadConfig, UavConfig, VisionConfig, scenario_from_dict
from ecaaf.errors import ConfigError, InputError
from ecaaf.offload.model import (
    OffloadModel,
    crossover_uplink_bps,
    downlink_delivered,
    local_timing,
    loss_probability,
    offload_timing,
    select_mode,
    speed_limit_mps,
)

V = VisionConfig()  # 1 Mbit/frame, 2 frames/m
O = OffloadConfig(downlink_model="threshold")  # T_p = 0, lost below -5 dB, local 6 frames/s
U = UavConfig()  # 15 m/s


def test_paper_example_10_mbps_gives_5_mps() -> None:
    t = offload_timing(10e6, 50e6, 10.0, 0.0, V, O)
    assert t.uplink_s == pytest.approx(0.1)
    assert t.update_rate_hz == pytest.approx(10.0)
    assert speed_limit_mps(t.update_rate_hz, 2.0, 15.0) == pytest.approx(5.0)
    d = OffloadModel(V, O, U).decide(10e6, 50e6, 10.0, 0.0)
    assert d.mode == "edge" and d.speed_limit_mps == pytest.approx(5.0)


def test_speed_is_capped_by_the_uav() -> None:
    assert speed_limit_mps(40.0, 2.0, 15.0) == 15.0
    assert speed_limit_mps(0.0, 2.0, 15.0) == 0.0


def test_serial_and_pipelined_timing_by_hand() -> None:
    o = OffloadConfig(edge_processing_s=0.015)
    # T_up = 1e6 / 8e6 = 0.125 s, T_dn = 2e5 / 2e7 = 0.01 s, T_p = 0.015 s
    t = offload_timing(8e6, 20e6, 3.0, 2e5, V, o)
    assert (t.uplink_s, t.downlink_s, t.processing_s) == pytest.approx((0.125, 0.01, 0.015))
    assert t.latency_s == pytest.approx(0.15)
    assert t.frame_rate_hz == pytest.approx(1 / 0.15)
    assert t.loss_probability == 0.0 and t.update_rate_hz == pytest.approx(1 / 0.15)
    p = offload_timing(8e6, 20e6, 3.0, 2e5, V, o, pipelined=True)
    assert p.latency_s == pytest.approx(0.15) and p.update_rate_hz == pytest.approx(8.0)


def test_lost_downlink_messages_lower_the_update_rate() -> None:
    # SINR per frame: two of four below -5 dB -> half the feature messages are lost
    sinr = [-10.0, 0.0, 5.0, -6.0]
    assert loss_probability(sinr, -5.0) == 0.5
    assert downlink_delivered(sinr, -5.0).tolist() == [False, True, True, False]
    t = offload_timing(10e6, 50e6, sinr, 0.0, V, O)
    assert t.frame_rate_hz == pytest.approx(10.0)
    assert t.update_rate_hz == pytest.approx(5.0)
    assert loss_probability(-5.0, -5.0) == 0.0  # at the threshold the message gets through
    lost = OffloadModel(V, O, U).decide(30e6, 50e6, -12.0, 1e5)
    assert lost.edge.update_rate_hz == 0.0 and lost.mode == "local"
    assert lost.update_rate_hz == pytest.approx(6.0) and lost.speed_limit_mps == pytest.approx(3.0)


def test_local_mode() -> None:
    t = local_timing(OffloadConfig(local_frame_rate_hz=4.0))
    assert (t.mode, t.update_rate_hz, t.latency_s, t.loss_probability) == ("local", 4.0, 0.25, 0.0)


def test_mode_switches_at_the_crossover_capacity() -> None:
    m = OffloadModel(V, O, U)
    # local 6 frames/s; T_dn = 2e5 / 2e7 = 0.01 s -> C* = 1e6 / (1/6 - 0.01) = 6.3830 Mbit/s
    c = m.crossover_uplink_bps(20e6, 2e5)
    assert c == pytest.approx(1e6 / (1 / 6 - 0.01))
    assert c == pytest.approx(6.382979e6, rel=1e-6)
    assert m.decide(c * (1 - 1e-6), 20e6, 10.0, 2e5).mode == "local"
    assert m.decide(c * (1 + 1e-6), 20e6, 10.0, 2e5).mode == "edge"
    edge_at_c = m.edge(c, 20e6, 10.0, 2e5)
    assert edge_at_c.update_rate_hz == pytest.approx(6.0)
    assert select_mode(edge_at_c, m.local)[0] == "local"  # tie -> stay local
    # with half the messages lost the edge must be twice as fast: 1e6 / (1/12 - 0.01)
    c_half = crossover_uplink_bps(6.0, 1e6, feature_bits=2e5, downlink_bps=20e6, loss=0.5)
    assert c_half == pytest.approx(1e6 / (1 / 12 - 0.01))
    sinr = [-10.0, 0.0]
    assert m.decide(c_half * 0.999, 20e6, sinr, 2e5).mode == "local"
    assert m.decide(c_half * 1.001, 20e6, sinr, 2e5).mode == "edge"
    # pipelined: C* = F r_L / (1 - p)
    assert crossover_uplink_bps(
        6.0, 1e6, feature_bits=2e5, downlink_bps=20e6, pipelined=True
    ) == pytest.approx(6e6)


def test_crossover_is_infinite_when_edge_can_never_win() -> None:
    assert math.isinf(crossover_uplink_bps(6.0, 1e6, processing_s=0.2))
    assert math.isinf(crossover_uplink_bps(6.0, 1e6, loss=1.0))
    assert math.isinf(crossover_uplink_bps(6.0, 1e6, feature_bits=1e6, downlink_bps=1e6, pipelined=True))


def test_zero_uplink_means_no_edge_updates() -> None:
    t = offload_timing(0.0, 20e6, 10.0, 1e5, V, O)
    assert math.isinf(t.uplink_s) and t.update_rate_hz == 0.0


@pytest.mark.parametrize(
    ("call", "field"),
    [
        (lambda: offload_timing(-1.0, 1e6, 0.0, 0.0, V, O), "uplink_bps"),
        (lambda: offload_timing(1e6, float("nan"), 0.0, 0.0, V, O), "downlink_bps"),
        (lambda: offload_timing(1e6, 1e6, 0.0, -5.0, V, O), "feature_bits"),
        (lambda: offload_timing(1e6, 1e6, float("nan"), 0.0, V, O), "downlink_sinr_db"),
        (lambda: offload_timing(1e6, 1e6, [], 0.0, V, O), "downlink_sinr_db"),
        (
            lambda: offload_timing(1e6, 1e6, 0.0, 0.0, VisionConfig.model_construct(frame_bits=0.0), O),
            "vision.frame_bits",
        ),
        (lambda: crossover_uplink_bps(6.0, -1.0), "frame_bits"),
        (lambda: crossover_uplink_bps(6.0, 1e6, loss=1.5), "loss"),
        (lambda: speed_limit_mps(-1.0, 2.0, 15.0), "update_rate_hz"),
        (lambda: speed_limit_mps(1.0, 0.0, 15.0), "frames_per_m"),
    ],
)
def test_bad_input_names_the_field(call, field: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(InputError, match=field):
        call()


@pytest.mark.parametrize(
    ("section", "field", "value"),
    [
        ("vision", "frame_bits", 0.0),
        ("vision", "frame_bits", -1e6),
        ("vision", "frames_per_m", 0.0),
        ("offload", "local_frame_rate_hz", 0.0),
        ("offload", "edge_processing_s", -0.1),
    ],
)
def test_bad_config_names_the_field(section: str, field: str, value: float) -> None:
    with pytest.raises(ConfigError, match=rf"^{section}\.{field}:"):
        scenario_from_dict({section: {field: value}})


def test_predicted_speed_field_equals_scalar_decisions() -> None:
    from ecaaf.config import scenario_from_dict
    from ecaaf.offload.model import OffloadModel, predicted_speed_limit_mps

    s = scenario_from_dict({"offload": {"downlink_model": "threshold"}})
    rng = np.random.default_rng(0)
    up = rng.uniform(0, 40e6, 200)
    dn = rng.uniform(1e5, 50e6, 200)
    sinr = rng.uniform(-15, 20, 200)
    for pipelined in (False, True):
        m = OffloadModel(s.vision, s.offload, s.uav, pipelined=pipelined)
        field = predicted_speed_limit_mps(m, up, downlink_bps=dn, downlink_sinr_db=sinr, feature_bits=3e5)
        scalar = [m.decide(u, d, q, 3e5).speed_limit_mps for u, d, q in zip(up, dn, sinr, strict=True)]
        assert np.allclose(field, scalar, rtol=1e-12, atol=0)
    # the paper's example as a field: 10 Mbit/s -> 5 m/s
    m = OffloadModel(s.vision, s.offload, s.uav)
    assert predicted_speed_limit_mps(m, np.array([10e6]))[0] == 5.0
