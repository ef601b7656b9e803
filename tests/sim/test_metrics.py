"""Mission metrics against hand-computed traces."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from ecaaf.errors import InputError
from ecaaf.sim.energy import propulsion_power_w
from ecaaf.sim.metrics import MissionMetrics, compute_metrics
from ecaaf.sim.trace import MissionResult, Trace, TraceRecorder
from ecaaf.world.city import City, rasterize_boxes


def _straight(
    times: list[float],
    xs: list[float],
    nlos_rows: set[int],
    local_rows: set[int] = frozenset(),
    z: float = 30.0,
    fallback_rows: set[int] = frozenset(),
    serving: list[int] | None = None,
) -> Trace:
    rec = TraceRecorder()
    for k, (t, x) in enumerate(zip(times, xs, strict=True)):
        nlos = k in nlos_rows
        rec.append(
            t_s=t,
            x_m=x,
            y_m=5.0,
            z_m=z,
            vx_mps=10.0,
            vy_mps=0.0,
            vz_mps=0.0,
            serving_bs=0 if serving is None else serving[k],
            true_state=2 if nlos else 0,
            predicted_state=0,
            uplink_bps=10e6 if nlos else 20e6,
            downlink_bps=1e7,
            downlink_sinr_db=0.0,
            mode=1 if k in local_rows else 0,
            update_rate_hz=5.0,
            speed_limit_mps=10.0,
            coverage=0.0,
            solver_status=0,
            fallback=k in fallback_rows,
            camera_yaw_rad=0.0,
        )
    return rec.freeze()


def test_straight_flight_with_known_nlos_segment() -> None:
    # 0..100 m at 10 m/s, 1 s steps; rows 3-6 NLoS -> steps [30, 70) m NLoS = 40 m of 100 m.
    times = [float(k) for k in range(11)]
    tr = _straight(
        times, [10.0 * k for k in range(11)], {3, 4, 5, 6}, local_rows={0, 1}, fallback_rows={2, 9}
    )
    m = compute_metrics(MissionResult("ecaaf", tr, "arrived"))
    assert m.distance_m == pytest.approx(100.0)
    assert m.duration_s == pytest.approx(10.0)
    assert m.nlos_distance_ratio_pct == pytest.approx(40.0)
    assert m.nlos_duration_s == pytest.approx(4.0)
    assert m.mean_uplink_mbps == pytest.approx((6 * 20 + 4 * 10) / 10)
    assert m.local_mode_share_pct == pytest.approx(20.0)
    assert m.fallbacks == 2 and m.collisions == 0 and m.arrived
    assert m.energy_j == pytest.approx(10.0 * float(propulsion_power_w(10.0)))


def test_last_row_state_does_not_count() -> None:
    tr = _straight([0.0, 1.0, 2.0], [0.0, 10.0, 20.0], {2})
    assert compute_metrics(MissionResult("b", tr, "arrived")).nlos_distance_ratio_pct == 0.0


def test_uneven_steps_weight_by_time_and_length() -> None:
    # Step 0: 1 s, 10 m LoS; step 1: 3 s, 10 m NLoS (slow); distance ratio 50 %, time-mean uplink.
    tr = _straight([0.0, 1.0, 4.0], [0.0, 10.0, 20.0], {1})
    m = compute_metrics(MissionResult("b", tr, "time_limit"))
    assert m.nlos_distance_ratio_pct == pytest.approx(50.0)
    assert m.mean_uplink_mbps == pytest.approx((1 * 20 + 3 * 10) / 4)
    assert not m.arrived and m.end_reason == "time_limit"


def test_single_row_and_hover() -> None:
    tr = _straight([0.0], [3.0], {0})
    m = compute_metrics(MissionResult("b", tr, "unreachable"))
    assert m.distance_m == 0.0 and m.nlos_distance_ratio_pct == 0.0 and m.mean_uplink_mbps == 10.0


def test_collisions_counted_against_city() -> None:
    heights = rasterize_boxes(np.array([[40.0, 0.0, 60.0, 20.0, 35.0]]), (100, 20), 1.0)
    city = City(1.0, heights, np.array([[40.0, 0.0, 60.0, 20.0, 35.0]]))
    xs = [10.0 * k for k in range(10)]
    tr = _straight([float(k) for k in range(10)], xs, set(), z=30.0)  # rows at x = 40, 50 inside
    assert compute_metrics(MissionResult("b", tr, "arrived"), city).collisions == 2
    high = _straight([float(k) for k in range(10)], xs, set(), z=40.0)
    assert compute_metrics(MissionResult("b", high, "arrived"), city).collisions == 0
    assert compute_metrics(MissionResult("b", high, "collision"), city).collisions == 1


def test_bad_traces_rejected() -> None:
    with pytest.raises(InputError, match="empty"):
        compute_metrics(MissionResult("b", TraceRecorder().freeze(), "arrived"))
    with pytest.raises(InputError, match="increasing"):
        compute_metrics(MissionResult("b", _straight([0.0, 0.0], [0.0, 1.0], set()), "arrived"))


def test_dict_round_trip_is_json_exact() -> None:
    tr = _straight([0.0, 0.1, 0.2], [0.0, 1.0 / 3, 2.0 / 3], {1})
    m = compute_metrics(MissionResult("globemap", tr, "arrived"))
    back = MissionMetrics.from_dict(json.loads(json.dumps(m.to_dict())))
    assert back == m
    with pytest.raises(InputError):
        MissionMetrics.from_dict({**m.to_dict(), "extra": 1})


def test_wall_time_is_not_part_of_the_record() -> None:
    """A runner's wall time rides along (the campaign's timing files) but never enters the
    record or equality: records stay byte-identical between runs."""
    tr = _straight([0.0, 0.1, 0.2], [0.0, 1.0 / 3, 2.0 / 3], {1})
    m = compute_metrics(MissionResult("ecaaf", tr, "arrived"))
    timed = dataclasses.replace(m, wall_s=1.25)
    assert timed == m and timed.to_dict() == m.to_dict() and "wall_s" not in m.to_dict()
    with pytest.raises(InputError):
        MissionMetrics.from_dict({**m.to_dict(), "wall_s": 1.25})


def test_to_dict_coerces_numpy_scalars() -> None:
    m = MissionMetrics(
        "b",
        "arrived",
        np.bool_(True),
        np.float64(1.0),
        2.0,
        3.0,
        4.0,
        5.0,
        6.0,
        np.int64(2),
        np.int64(0),
        7.0,
    )  # type: ignore[arg-type]
    d = m.to_dict()
    assert type(d["fallbacks"]) is int and type(d["arrived"]) is bool and type(d["distance_m"]) is float
    json.dumps(d)


def test_handover_figures_by_hand() -> None:
    from ecaaf.sim.trace import INTERRUPTED_COLUMN

    # 12 rows of 0.5 s: BS 0 -> 1 at row 2, back to 0 at row 3 (a 0.5 s stay: ping-pong), to 1 at
    # row 6 (a 1.5 s stay on BS 0: none), to 2 at row 9; each interrupts its own row
    serving = [0, 0, 1, 0, 0, 0, 1, 1, 1, 2, 2, 2]
    times = [0.5 * k for k in range(12)]
    tr = _straight(times, [float(k) for k in range(12)], set(), serving=serving)
    cut = np.zeros(12, dtype=bool)
    cut[[2, 3, 6, 9]] = True
    m = compute_metrics(MissionResult("ecaaf", tr.with_column(INTERRUPTED_COLUMN, cut), "arrived"))
    assert (m.handovers, m.ping_pongs) == (4, 1)
    assert m.interruption_s == 2.0
    # rows 0, 1, 3, 4, 5 on BS 0; 2, 6, 7, 8 on BS 1; 9, 10 on BS 2 (the last row starts no step)
    assert m.serving_time_s == {"0": 2.5, "1": 2.0, "2": 1.0}
    assert MissionMetrics.from_dict(json.loads(json.dumps(m.to_dict()))) == m
    # without the column (mode fixed): no handover figures, in the record neither
    plain = compute_metrics(MissionResult("ecaaf", tr, "arrived"))
    assert plain.handovers is None and "handovers" not in plain.to_dict()
