"""Learned speed belief: prior = the offloading model, convergence to the stream's mean slowness,
pooling across bands, the physical limit, the measured limit at the UAV, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from ecaaf.errors import InputError
from ecaaf.offload.speed_belief import NLOS_STATE, LearnedSpeedBelief

BS = np.array([0.0, 0.0, 25.0])
V_MAX = 15.0


def model(xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A model whose limits vary in space: LoS 12 m/s falling with distance, NLoS 9 m/s."""
    p = np.asarray(xyz, dtype=float)
    d = np.hypot(p[..., 0], p[..., 1])
    return 12.0 - 0.01 * d, np.full(p.shape[:-1], 9.0)


def belief(**kw: object) -> LearnedSpeedBelief:
    return LearnedSpeedBelief(model, BS, V_MAX, **kw)  # type: ignore[arg-type]


def random_points(rng: np.random.Generator, n: int) -> np.ndarray:
    return np.column_stack([rng.uniform(-300, 300, n), rng.uniform(-300, 300, n), rng.uniform(10, 50, n)])


def test_prior_is_the_offloading_model_with_no_data() -> None:
    """No data: the belief's slowness in each state is the model's, and the expected speed at LoS
    probability P is the harmonic mixture 1 / (P / v_L + (1 - P) / v_N)."""
    b = belief()
    rng = np.random.default_rng(0)
    pts = random_points(rng, 500)
    p = rng.random(500)
    v_l, v_n = model(pts)
    np.testing.assert_array_equal(b.corrections(), 1.0)
    np.testing.assert_allclose(b.expected_speed_limit_mps(pts, 1.0), v_l, rtol=1e-14)
    np.testing.assert_allclose(
        b.expected_speed_limit_mps(pts, p), 1.0 / (p / v_l + (1 - p) / v_n), rtol=1e-14
    )


def test_converges_to_the_streams_mean_slowness_with_the_stated_shrinkage() -> None:
    """NLoS steps in one band with measured limits 3 m/s (onboard after downlink loss) 70 % of the
    time and 10 m/s otherwise: after T seconds the band's slowness is the shrinkage mean
    (tau * 1 + T * q_bar) / (tau + T) times the model's, q_bar = E[1/v] * v_model, and it tends
    to E[1/v] = 0.7/3 + 0.3/10 s/m; its speed to 1 / E[1/v] (the speed of the expected time)."""
    b = belief()
    rng = np.random.default_rng(1)
    n, dt = 20_000, 0.1
    v = np.where(rng.random(n) < 0.7, 3.0, 10.0)
    pos = np.tile([[120.0, 30.0, 35.0]], (n, 1))  # one band: altitude [30, 40), distance [100, 200)
    b.observe(pos, 0.0, v, dt)
    here = np.array([130.0, 10.0, 33.0])  # another point of the same band
    q_bar = float(np.mean(9.0 / v))
    t = n * dt
    # the state pool has the same data: r_s = (tau + T q)/(tau + T); the band shrinks towards it
    r_s = (10.0 + t * q_bar) / (10.0 + t)
    r_b = (10.0 * r_s + t * q_bar) / (10.0 + t)
    assert b.corrections()[NLOS_STATE, 2, 2] == pytest.approx(r_b, rel=1e-12)
    w = float(b.expected_slowness_s_per_m(here, 0.0))
    assert w == pytest.approx(r_b / 9.0, rel=1e-12)
    true_w = 0.7 / 3.0 + 0.3 / 10.0
    assert w == pytest.approx(true_w, rel=0.02)
    assert float(b.expected_speed_limit_mps(here, 0.0)) == pytest.approx(1.0 / true_w, rel=0.02)
    # LoS is untouched by NLoS data
    assert float(b.expected_speed_limit_mps(here, 1.0)) == pytest.approx(float(model(here)[0]), rel=1e-14)


def test_an_empty_band_takes_its_states_pooled_correction() -> None:
    """The downlink bottleneck learnt in NLoS at 35 m also slows NLoS predictions at 15 m (a band
    with no data takes the state's pooled ratio); the band with data is closer to its own."""
    b = belief()
    b.observe(np.tile([[120.0, 30.0, 35.0]], (3000, 1)), 0.0, 3.0, 0.1)
    r = b.corrections()
    pooled = (10.0 + 300.0 * 3.0) / (10.0 + 300.0)  # q = 9 / 3
    assert r[NLOS_STATE, 0, 0] == pytest.approx(pooled, rel=1e-12)
    assert r[NLOS_STATE, 2, 2] > pooled
    low = np.array([20.0, 10.0, 15.0])
    assert float(b.expected_speed_limit_mps(low, 0.0)) == pytest.approx(9.0 / pooled, rel=1e-12)
    np.testing.assert_array_equal(r[0], 1.0)


def test_never_faster_than_the_uav_and_always_positive() -> None:
    """Random streams with measured limits up to twice v_max and a model predicting up to three
    times it: every expected limit is in (0, v_max], the measured one near the UAV too."""
    rng = np.random.default_rng(2)

    def wild(xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = np.asarray(xyz, dtype=float)
        return 45.0 * np.abs(np.sin(p[..., 0])) + 0.1, 30.0 * np.abs(np.cos(p[..., 1])) + 0.1

    b = LearnedSpeedBelief(wild, BS, V_MAX)
    for _ in range(20):
        pts = random_points(rng, 200)
        b.observe(pts, rng.random(200), rng.uniform(0.05, 2 * V_MAX, 200), rng.uniform(0.0, 0.2, 200))
        q = random_points(rng, 1000)
        v = b.expected_speed_limit_mps(q, rng.random(1000), current_m=q[0], measured_mps=3 * V_MAX)
        assert np.all(v > 0) and np.all(v <= V_MAX)
        w_l, w_n = b.state_slowness_s_per_m(q)
        assert np.all(w_l >= 1 / V_MAX) and np.all(w_n >= 1 / V_MAX)


def test_the_measured_limit_rules_at_the_current_position() -> None:
    """Within current_radius_m of the UAV the measured limit, beyond twice it the belief, linear
    in slowness between."""
    b = belief(current_radius_m=5.0)
    here = np.array([100.0, 0.0, 30.0])
    pts = here + np.array([[0, 0, 0], [3.0, 0, 0], [7.5, 0, 0], [0, 10.0, 0], [0, 40.0, 0]])
    v = b.expected_speed_limit_mps(pts, 1.0, current_m=here, measured_mps=3.0)
    far = b.expected_speed_limit_mps(pts, 1.0)
    assert v[0] == pytest.approx(3.0) and v[1] == pytest.approx(3.0)
    assert 1.0 / v[2] == pytest.approx(0.5 / 3.0 + 0.5 / far[2], rel=1e-12)
    assert v[3] == pytest.approx(far[3]) and v[4] == pytest.approx(far[4])


def test_deterministic_and_batch_equals_stream() -> None:
    rng = np.random.default_rng(3)
    pts, p, v, dt = (
        random_points(rng, 400),
        rng.random(400),
        rng.uniform(1, 15, 400),
        rng.uniform(0, 0.2, 400),
    )
    a, b, c = belief(), belief(), belief()
    a.observe(pts, p, v, dt)
    b.observe(pts, p, v, dt)
    for k in range(400):
        c.observe(pts[k], p[k], v[k], dt[k])
    q = random_points(rng, 100)
    np.testing.assert_array_equal(a.expected_speed_limit_mps(q, 0.3), b.expected_speed_limit_mps(q, 0.3))
    np.testing.assert_allclose(
        a.expected_speed_limit_mps(q, 0.3), c.expected_speed_limit_mps(q, 0.3), rtol=1e-12
    )


@pytest.mark.parametrize(
    ("call", "field"),
    [
        (lambda b: b.observe(np.zeros((1, 3)), 1.5, 3.0, 0.1), "p_los"),
        (lambda b: b.observe(np.zeros((1, 3)), 1.0, 0.0, 0.1), "speed_limit_mps"),
        (lambda b: b.observe(np.zeros((1, 3)), 1.0, 3.0, -0.1), "dt_s"),
        (lambda b: b.observe(np.full((1, 3), np.nan), 1.0, 3.0, 0.1), "xyz_m"),
        (lambda b: b.expected_speed_limit_mps(np.zeros((1, 3)), 1.0, current_m=np.zeros(3)), "measured_mps"),
        (lambda b: LearnedSpeedBelief(model, BS, V_MAX, altitude_edges_m=(30.0, 20.0)), "altitude_edges_m"),
        (lambda b: LearnedSpeedBelief(model, BS, V_MAX, bin_strength_s=0.0), "bin_strength_s"),
    ],
)
def test_bad_input_names_the_field(call, field: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(InputError, match=field):
        call(belief())
