"""The offloading model with the fading delivery model: update rate, mode choice, speed field and
crossover use the delivery probability and the retransmission delay consistently; the threshold
model is untouched by the new option."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ecaaf.config import Scenario, scenario_from_dict
from ecaaf.errors import InputError
from ecaaf.offload.model import OffloadModel, offload_timing, predicted_speed_limit_mps


def fading() -> Scenario:
    return scenario_from_dict({"offload": {"downlink_model": "fading"}})


def threshold() -> Scenario:
    return scenario_from_dict({"offload": {"downlink_model": "threshold"}})


def model(s: Scenario, *, pipelined: bool = False) -> OffloadModel:
    return OffloadModel(s.vision, s.offload, s.uav, radio=s.radio, pipelined=pipelined)


def test_fading_model_needs_the_radio_section() -> None:
    s = fading()
    with pytest.raises(InputError, match="radio"):
        OffloadModel(s.vision, s.offload, s.uav)
    t = threshold()
    assert OffloadModel(t.vision, t.offload, t.uav).delivery is None


@pytest.mark.parametrize("los", [None, False, True])
def test_edge_timing_uses_delivery_probability_and_busy_time(los: bool | None) -> None:
    s = fading()
    m = model(s)
    assert m.delivery is not None
    up, sinr, bits = 20e6, -2.0, 4e5
    _, prob, delay, busy = m.delivery.stats_one(sinr, bits, los)
    t = m.edge(up, 1e6, sinr, bits, los=los)
    t_up = 1e6 / up
    assert t.uplink_s == t_up and t.downlink_s == busy
    assert t.frame_rate_hz == pytest.approx(1.0 / (t_up + busy), rel=1e-15)
    assert t.loss_probability == pytest.approx(1.0 - prob, rel=1e-15)
    assert t.update_rate_hz == pytest.approx(prob / (t_up + busy), rel=1e-14)
    assert t.latency_s == pytest.approx(t_up + delay, rel=1e-15)
    # pipelined: the bottleneck stage, max(T_up, T_p, busy)
    tp = model(s, pipelined=True).edge(up, 1e6, sinr, bits, los=los)
    assert tp.update_rate_hz == pytest.approx(prob / max(t_up, busy), rel=1e-14)
    # los=None is the Rayleigh (NLoS) fading
    if los is None:
        assert t == m.edge(up, 1e6, sinr, bits, los=False)


@pytest.mark.parametrize("los", [False, True])
def test_mode_follows_the_delivery_probability(los: bool) -> None:
    m = model(fading())
    assert m.delivery is not None
    sinr = np.linspace(-20.0, 20.0, 161)
    decisions = [m.decide(25e6, 1e6, float(x), 4e5, los=los) for x in sinr]
    modes = np.array([d.mode == "edge" for d in decisions])
    prob = m.delivery.stats(sinr, 4e5, los).probability
    assert not modes[0] and modes[-1]
    assert np.all(np.diff(modes.astype(int)) >= 0)  # one switch, local -> edge, as P rises
    # the switch is where P / (T_up + busy) first beats the onboard rate
    rates = np.array([d.edge.update_rate_hz for d in decisions])
    assert np.all(np.diff(rates) >= -1e-12)
    assert np.array_equal(modes, rates > m.local.update_rate_hz)
    assert prob[modes].min() > prob[~modes].max()
    for d in decisions:
        assert d.speed_limit_mps == pytest.approx(min(15.0, d.update_rate_hz / 2.0))
        assert d.frame_rate_hz == (d.edge if d.mode == "edge" else d.local).frame_rate_hz


def test_smooth_instead_of_a_cliff() -> None:
    """Threshold model: the edge's update rate jumps from 0 to full at -5 dB; fading: it rises
    over several dB."""
    s_thr, s_fad = threshold(), fading()
    m_thr = OffloadModel(s_thr.vision, s_thr.offload, s_thr.uav)
    m_fad = model(s_fad)
    sinr = np.linspace(-15.0, 10.0, 251)
    r_thr = np.array([m_thr.edge(25e6, 0.0, float(x), 0.0).update_rate_hz for x in sinr])
    r_fad = np.array([m_fad.edge(25e6, 0.0, float(x), 4e5, los=False).update_rate_hz for x in sinr])
    assert set(np.unique(r_thr)) == {0.0, 25.0}  # the cliff
    # before the first message the fading model assumes offload.predicted_message_bits
    assert m_fad.edge(25e6, 0.0, -3.0, 0.0) == m_fad.edge(
        25e6, 0.0, -3.0, s_fad.offload.predicted_message_bits
    )
    inside = (r_fad > 0.05 * r_fad.max()) & (r_fad < 0.95 * r_fad.max())
    assert np.ptp(sinr[inside]) > 5.0


def test_retransmissions_raise_the_update_rate_at_low_sinr() -> None:
    rates = []
    for m_retx in (0, 1, 3):
        s = scenario_from_dict(
            {"offload": {"downlink_model": "fading", "downlink_max_retransmissions": m_retx}}
        )
        rates.append(model(s).edge(25e6, 0.0, -3.0, 4e5, los=False).update_rate_hz)
    assert rates[0] < rates[1] < rates[2]


def test_no_fading_limit_is_the_threshold_model() -> None:
    """K -> inf (40 dB): the fading model's edge timing is the threshold model's with the
    threshold 2^(B / (W T)) - 1 and T_dn = B / C_dn."""
    s = scenario_from_dict({"offload": {"downlink_model": "fading"}, "radio": {"los_rician_k_db": 40.0}})
    m = model(s)
    bits, w, slot = 4e5, s.radio.downlink_bandwidth_hz, s.offload.downlink_slot_s
    thr_db = 10 * math.log10(2.0 ** (bits / (w * slot)) - 1.0)
    thr = scenario_from_dict({"offload": {"downlink_sinr_threshold_db": thr_db}})
    for sinr in (thr_db - 1.0, thr_db + 1.0, 5.0, 20.0):
        c_dn = w * math.log2(1 + 10 ** (sinr / 10))
        old = offload_timing(20e6, c_dn, sinr, bits, thr.vision, thr.offload)
        new = m.edge(20e6, c_dn, sinr, bits, los=True)
        assert new.update_rate_hz == pytest.approx(old.update_rate_hz, rel=1e-3, abs=1e-9)
        if old.loss_probability == 0.0:
            assert new.latency_s == pytest.approx(old.latency_s, rel=1e-3)


def test_message_latency_draws_from_the_given_stream() -> None:
    m = model(fading())
    assert m.delivery is not None
    s = Scenario()
    rng_a, rng_b = s.rng("offload", "delivery", "t"), s.rng("offload", "delivery", "t")
    lat = m.message_latency_s(rng_a, 20e6, 0.0, -1.0, 4e5, los=True)
    dl = m.delivery.draw(rng_b, -1.0, 4e5, True)
    assert (lat is None) == (dl is None)
    if lat is not None and dl is not None:
        assert lat == pytest.approx(1e6 / 20e6 + dl, rel=1e-15)
    # empirical delivered share over many messages against the closed form
    n = 5000
    got = [m.message_latency_s(rng_a, 20e6, 0.0, -4.0, 4e5, los=False) for _ in range(n)]
    p = float(m.delivery.stats(-4.0, 4e5, False).probability)
    share = sum(x is not None for x in got) / n
    assert abs(share - p) <= 4 * math.sqrt(p * (1 - p) / n)


def test_threshold_model_unchanged_by_the_new_fields() -> None:
    """The threshold model gives exactly the old arithmetic, with or without the radio section,
    and never touches the delivery stream."""
    s = threshold()
    old = OffloadModel(s.vision, s.offload, s.uav)
    new = OffloadModel(s.vision, s.offload, s.uav, radio=s.radio)
    rng = np.random.default_rng(0)
    for up, dn, sinr, bits, los in zip(
        rng.uniform(0, 40e6, 100),
        rng.uniform(1e5, 50e6, 100),
        rng.uniform(-15, 20, 100),
        rng.uniform(0, 5e5, 100),
        rng.random(100) < 0.5,
        strict=True,
    ):
        a = old.decide(up, dn, sinr, bits)
        b = new.decide(up, dn, sinr, bits, los=bool(los))
        assert a == b  # bit for bit
        assert a.edge == offload_timing(up, dn, sinr, bits, s.vision, s.offload)
        stream = s.rng("offload", "delivery", "x")
        before = stream.bit_generator.state
        lat = new.message_latency_s(stream, up, dn, sinr, bits, los=bool(los))
        assert stream.bit_generator.state == before
        assert lat == (None if sinr < s.offload.downlink_sinr_threshold_db else a.edge.latency_s)


@pytest.mark.parametrize("pipelined", [False, True])
def test_predicted_speed_field_equals_scalar_decisions(pipelined: bool) -> None:
    s = fading()
    m = model(s, pipelined=pipelined)
    rng = np.random.default_rng(1)
    up = rng.uniform(0, 40e6, 200)
    sinr = rng.uniform(-15, 20, 200)
    los = rng.random(200) < 0.5
    field = predicted_speed_limit_mps(m, up, downlink_sinr_db=sinr, feature_bits=3e5, downlink_los=los)
    scalar = [
        m.decide(u, 0.0, q, 3e5, los=bool(lo)).speed_limit_mps for u, q, lo in zip(up, sinr, los, strict=True)
    ]
    np.testing.assert_allclose(field, scalar, rtol=1e-12, atol=0)
    # unknown state: Rayleigh; no size given: offload.predicted_message_bits
    field_unknown = predicted_speed_limit_mps(m, up, downlink_sinr_db=sinr)
    scalar_unknown = [
        m.decide(u, 0.0, q, s.offload.predicted_message_bits).speed_limit_mps
        for u, q in zip(up, sinr, strict=True)
    ]
    np.testing.assert_allclose(field_unknown, scalar_unknown, rtol=1e-12, atol=0)
    # no SINR predicted (baseline, ECAAF): no loss, as with the threshold model
    thr = threshold()
    m_thr = OffloadModel(thr.vision, thr.offload, thr.uav, pipelined=pipelined)
    assert np.array_equal(predicted_speed_limit_mps(m, up), predicted_speed_limit_mps(m_thr, up))


def test_crossover_with_the_fading_model() -> None:
    m = model(fading())
    sinr, bits = -2.0, 4e5
    c = m.crossover_uplink_bps(0.0, bits, downlink_sinr_db=sinr, los=False)
    assert math.isfinite(c)
    assert m.decide(c * (1 - 1e-6), 0.0, sinr, bits, los=False).mode == "local"
    assert m.decide(c * (1 + 1e-6), 0.0, sinr, bits, los=False).mode == "edge"
    with pytest.raises(InputError, match="downlink_sinr_db"):
        m.crossover_uplink_bps(0.0, bits)
    # hopeless downlink: the edge can never win
    assert math.isinf(m.crossover_uplink_bps(0.0, bits, downlink_sinr_db=-40.0, los=True))


def test_fading_timing_bad_input_names_the_field() -> None:
    m = model(fading())
    for call, name in [
        (lambda: m.edge(-1.0, 0.0, 0.0, 1e5), "uplink_bps"),
        (lambda: m.edge(1e6, 0.0, math.nan, 1e5), "downlink_sinr_db"),
        (lambda: m.edge(1e6, 0.0, 0.0, -1.0), "feature_bits"),
    ]:
        with pytest.raises(InputError, match=name):
            call()
