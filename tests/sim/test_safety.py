"""Per-mission safety figures against a brute-force computation on a trace."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ecaaf.config import FAULT_KINDS, UavConfig
from ecaaf.errors import InputError
from ecaaf.sim.faults import FAULT_BITS, FAULT_COLUMN, FaultLog
from ecaaf.sim.safety import SPEED_TOL_MPS, MissionSafety, compute_safety
from ecaaf.sim.trace import MissionResult, TraceRecorder
from ecaaf.world.city import City, boxes_from_raster


def _city() -> City:
    heights = np.zeros((40, 40))
    heights[10:14, 10:20] = 25.0
    heights[25:30, 5:8] = 12.0
    return City(1.0, heights, boxes_from_raster(heights, 1.0), ())


def _result(rng: np.random.Generator, with_faults: bool, end: str = "time_limit") -> MissionResult:
    """A random walk over the city: some rows inside buildings, some out of the altitude bounds,
    some steps over their limit, replanning rows with every solver status."""
    n = 120
    rec = TraceRecorder()
    pos = np.column_stack([rng.uniform(0, 40, n), rng.uniform(0, 40, n), rng.uniform(8, 52, n)])
    pos[::20] = [12.5, 15.0, 20.0]  # inside the 25 m building
    status = np.where(rng.random(n) < 0.3, rng.integers(0, 3, n), 3)
    for k in range(n):
        limit = float(rng.uniform(2, 15))
        speed = limit + float(rng.choice([-1.0, 0.0, 1e-7, 0.5]))
        d = rng.normal(size=3)
        v = speed * d / np.linalg.norm(d)
        rec.append(
            t_s=0.1 * k,
            x_m=pos[k, 0],
            y_m=pos[k, 1],
            z_m=pos[k, 2],
            vx_mps=v[0],
            vy_mps=v[1],
            vz_mps=v[2],
            serving_bs=0,
            true_state=0,
            predicted_state=0,
            uplink_bps=1e7,
            downlink_bps=1e7,
            downlink_sinr_db=0.0,
            mode=int(rng.integers(0, 2)),
            update_rate_hz=10.0,
            speed_limit_mps=limit,
            coverage=0.0,
            solver_status=int(status[k]),
            fallback=False,
        )
    trace = rec.freeze()
    if not with_faults:
        return MissionResult("b", trace, end)  # type: ignore[arg-type]
    flags = rng.integers(0, 1 << len(FAULT_KINDS), n).astype(np.int16)
    onsets = {
        kind: tuple(sorted(rng.uniform(0, 12, int(rng.integers(0, 4))).tolist())) for kind in FAULT_KINDS
    }
    return MissionResult("b", trace.with_column(FAULT_COLUMN, flags), end, faults=FaultLog(onsets, 3, 1))  # type: ignore[arg-type]


def _brute_force(result: MissionResult, city: City, uav: UavConfig) -> dict[str, object]:
    tr = result.trace
    n = len(tr)
    rows = range(n)
    steps = range(n - 1)  # the last row starts no step
    clear = math.inf
    inside, bad_alt, over = [False] * n, [False] * n, [False] * n
    for k in rows:
        x, y, z = tr["x_m"][k], tr["y_m"][k], tr["z_m"][k]
        for (i, j), h in np.ndenumerate(city.heights_m):
            if h > 0:
                dx = max(i - x, 0.0, x - (i + 1))
                dy = max(j - y, 0.0, y - (j + 1))
                clear = min(clear, math.sqrt(dx * dx + dy * dy + max(z - h, 0.0) ** 2))
        inside[k] = z <= city.heights_m[int(x), int(y)]
        bad_alt[k] = z < uav.min_altitude_m - 1e-3 or z > uav.max_altitude_m + 1e-3
    excess = []
    for k in steps:
        s = math.sqrt(tr["vx_mps"][k] ** 2 + tr["vy_mps"][k] ** 2 + tr["vz_mps"][k] ** 2)
        excess.append(s - tr["speed_limit_mps"][k])
        over[k] = excess[-1] > SPEED_TOL_MPS
    source, current = [], 3
    for k in steps:
        if tr["solver_status"][k] != 3:
            current = int(tr["solver_status"][k])
        source.append(current)
    bad_t = [tr["t_s"][k] for k in rows if inside[k] or bad_alt[k] or over[k]]
    out: dict[str, object] = {
        "min_clearance_m": clear,
        "min_altitude_m": min(tr["z_m"]),
        "max_altitude_m": max(tr["z_m"]),
        "altitude_violations": sum(bad_alt),
        "max_speed_excess_mps": max(excess),
        "overspeed_steps": sum(over),
        "collisions": sum(inside),
        "steps": n - 1,
        "steps_shifted": source.count(1),
        "steps_brake": source.count(2),
        "steps_onboard": sum(tr["mode"][k] == 1 for k in steps),
    }
    if result.faults is not None:
        last_bad = max(bad_t) if bad_t else -math.inf
        for kind in FAULT_KINDS:
            onsets = result.faults.onsets_s[kind]
            active = sum(bool(tr[FAULT_COLUMN][k] & FAULT_BITS[kind]) for k in steps)
            out[kind] = (len(onsets), sum(o > last_bad for o in onsets), active)
    return out


@pytest.mark.parametrize("seed", range(3))
def test_safety_figures_equal_brute_force(seed: int) -> None:
    rng = np.random.default_rng(seed)
    city, uav = _city(), UavConfig()
    result = _result(rng, with_faults=seed > 0)
    got = compute_safety(result, city, uav)
    want = _brute_force(result, city, uav)
    for key in ("min_clearance_m", "min_altitude_m", "max_altitude_m", "max_speed_excess_mps"):
        assert getattr(got, key) == pytest.approx(want[key], abs=1e-12), key
    for key in (
        "altitude_violations",
        "overspeed_steps",
        "collisions",
        "steps",
        "steps_shifted",
        "steps_brake",
        "steps_onboard",
    ):
        assert getattr(got, key) == want[key], key
    assert (
        got.collisions > 0 and got.altitude_violations > 0 and got.overspeed_steps > 0
    )  # the walk hits all three
    for kind in FAULT_KINDS if result.faults is not None else ():
        t = got.faults.get(kind)
        injected, survived, steps = want[kind]  # type: ignore[misc]
        if t is None:  # a kind with no onset and no active step is left out
            assert injected == steps == 0
        else:
            assert (t.injected, t.survived, t.steps) == (injected, survived, steps)
    if result.faults is not None:
        assert (got.messages_lost, got.edge_timeouts) == (3, 1)
    assert MissionSafety.from_dict(got.to_dict()) == got


def test_a_clean_flight_survives_every_fault_and_collision_end_counts() -> None:
    rec = TraceRecorder()
    for k in range(11):  # a straight line at 30 m over the street y = 30, 5 m/s under a 6 m/s limit
        rec.append(
            t_s=0.5 * k, x_m=2.0 + 2.5 * k, y_m=30.0, z_m=30.0, vx_mps=5.0, vy_mps=0.0, vz_mps=0.0,
            serving_bs=0, true_state=0, predicted_state=0, uplink_bps=1e7, downlink_bps=1e7,
            downlink_sinr_db=0.0, mode=0, update_rate_hz=12.0, speed_limit_mps=6.0, coverage=0.0,
            solver_status=1 if k == 4 else 3, fallback=k == 4,
        )  # fmt: skip
    trace = rec.freeze().with_column(FAULT_COLUMN, np.full(11, FAULT_BITS["uplink_drop"], dtype=np.int16))
    log = FaultLog({"uplink_drop": (0.0,), "solver_failure": (2.0,)})
    s = compute_safety(MissionResult("b", trace, "arrived", faults=log), _city(), UavConfig())
    assert s.violations == 0 and s.max_speed_excess_mps == pytest.approx(-1.0)
    assert s.min_clearance_m == pytest.approx(math.sqrt(10.0**2 + 5.0**2))  # the 25 m roof's edge y = 20
    assert (s.steps_shifted, s.steps_brake, s.steps) == (6, 0, 10)  # from row 4 to the end
    assert s.faults["uplink_drop"].survived == 1 and s.faults["uplink_drop"].steps == 10
    assert s.faults["solver_failure"].survived == 1 and s.faults["solver_failure"].steps == 0
    crashed = compute_safety(MissionResult("b", trace, "collision", faults=log), _city(), UavConfig())
    assert crashed.collisions == 1 and crashed.faults["uplink_drop"].survived == 0


def test_tampered_safety_block_is_rejected() -> None:
    s = compute_safety(_result(np.random.default_rng(5), True), _city(), UavConfig()).to_dict()
    for bad in (
        {**s, "collisions": -0.5},
        {**s, "min_altitude_m": float("nan")},
        {**s, "extra": 1},
        {**s, "faults": {"meteor": {"injected": 1, "survived": 1, "steps": 0}}},
        {**s, "faults": {"csi_error": {"injected": 1, "survived": 2, "steps": 0}}},
        [1, 2],
    ):
        with pytest.raises(InputError):
            MissionSafety.from_dict(bad)
