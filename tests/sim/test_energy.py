"""Rotary-wing power model against Zeng, Xu, Zhang (TWC 2019) Table I check values."""

from __future__ import annotations

import numpy as np
import pytest

from ecaaf.sim.energy import (
    DEFAULT_ROTARY_WING,
    flight_power_w,
    min_power_speed_mps,
    mission_energy_j,
    propulsion_power_w,
)
from ecaaf.sim.trace import TraceRecorder


def test_derived_constants() -> None:
    p = DEFAULT_ROTARY_WING
    assert p.blade_profile_power_w == pytest.approx(79.86, abs=0.01)
    assert p.induced_power_w == pytest.approx(88.63, abs=0.01)
    assert p.tip_speed_mps == pytest.approx(120.0)
    assert p.induced_velocity_mps == pytest.approx(4.03, abs=0.005)


def test_power_check_values() -> None:
    got = propulsion_power_w([0.0, 5.0, 10.0, 15.0, 20.0])
    np.testing.assert_allclose(got, [168.5, 143.6, 126.0, 138.5, 178.3], atol=0.06)
    assert propulsion_power_w(0.0) == pytest.approx(
        DEFAULT_ROTARY_WING.blade_profile_power_w + DEFAULT_ROTARY_WING.induced_power_w
    )


def test_minimum_power_speed() -> None:
    v = min_power_speed_mps()
    assert v == pytest.approx(10.2, abs=0.05)
    assert float(propulsion_power_w(v)) == pytest.approx(126.0, abs=0.1)


def test_climb_adds_weight_times_rate_descent_not_credited() -> None:
    level = float(flight_power_w([3.0, 4.0, 0.0]))
    assert level == pytest.approx(float(propulsion_power_w(5.0)))
    assert float(flight_power_w([3.0, 4.0, 2.0])) == pytest.approx(level + 20.0 * 2.0)
    assert float(flight_power_w([3.0, 4.0, -2.0])) == pytest.approx(level)


def _row(rec: TraceRecorder, t: float, vx: float, vz: float = 0.0) -> None:
    rec.append(
        t_s=t,
        x_m=0.0,
        y_m=0.0,
        z_m=30.0,
        vx_mps=vx,
        vy_mps=0.0,
        vz_mps=vz,
        serving_bs=0,
        true_state=0,
        predicted_state=0,
        uplink_bps=1e6,
        downlink_bps=1e6,
        downlink_sinr_db=0.0,
        mode=0,
        update_rate_hz=1.0,
        speed_limit_mps=15.0,
        coverage=0.0,
        solver_status=0,
        fallback=False,
        camera_yaw_rad=0.0,
    )


def test_mission_energy_zero_order_hold() -> None:
    rec = TraceRecorder()
    _row(rec, 0.0, 10.0)  # 10 m/s for 2 s
    _row(rec, 2.0, 0.0, vz=1.0)  # hover-climb 1 m/s for 1 s
    _row(rec, 3.0, 20.0)  # last row: no interval
    expected = 2.0 * float(propulsion_power_w(10.0)) + 1.0 * (float(propulsion_power_w(0.0)) + 20.0)
    assert mission_energy_j(rec.freeze()) == pytest.approx(expected)
