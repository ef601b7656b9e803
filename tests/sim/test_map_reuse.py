"""Map reuse (paper Sec. VI): a second flight over the same route, from the first's map, is
faster and needs fewer frames; its invariants hold; over known space the speed limit is the
UAV's maximum, elsewhere the map-update limit."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ecaaf.config import Scenario, scenario_from_dict
from ecaaf.errors import InputError
from ecaaf.experiments.endpoints import mission_endpoints
from ecaaf.mapping.mapfile import MapState
from ecaaf.offload.model import speed_limit_over_known_mps
from ecaaf.planning.belief import FunctionBelief
from ecaaf.planning.known_space import KnownSpaceBelief
from ecaaf.sim.metrics import compute_metrics
from ecaaf.sim.mission import Mission
from ecaaf.world import build_city

SPEED_TOL_MPS = 1e-9


def small_scenario(seed: int) -> Scenario:
    """tests/sim/test_mission.py's 200 x 200 m dense city and 110 m mission, with 2 Mbit frames:
    the regime map reuse is for (paper Sec. VI: "the UAV mobility is limited by the uplink").
    In this small city the serving BS is near, and with the default 1 Mbit frames GlobeMap flies
    below its map-update limit anyway (there is then nothing for reuse to lift);
    :func:`test_a_second_flight_is_faster_and_needs_fewer_frames` checks the premise."""
    return scenario_from_dict(
        {
            "seed": seed,
            "area": {"size_x_m": 200.0, "size_y_m": 200.0},
            "mission": {"start_dest_distance_m": 110.0, "time_limit_s": 90.0},
            "vision": {"frame_bits": 2.0e6},
        }
    )


def test_speed_limit_over_known_space_by_hand() -> None:
    assert speed_limit_over_known_mps(3.0, 0.0, 15.0) == 3.0  # not over known space: the update limit
    assert speed_limit_over_known_mps(3.0, math.inf, 15.0) == 15.0  # all known within reach: v_max
    assert speed_limit_over_known_mps(3.0, 7.0, 15.0) == 7.0  # braking before unknown space
    assert speed_limit_over_known_mps(8.0, 5.0, 15.0) == 8.0  # never below the update limit
    assert speed_limit_over_known_mps(8.0, 20.0, 15.0) == 15.0
    with pytest.raises(InputError):
        speed_limit_over_known_mps(-1.0, 0.0, 15.0)


def test_known_space_belief_predicts_max_speed_only_above_proven_roofs() -> None:
    upper = np.full((4, 4), 150.0)  # never observed
    upper[1, 2] = 20.0  # proven: nothing above 20 m here
    base = FunctionBelief(
        2.0, np.zeros((4, 4)), lambda p: np.full(p.shape[:-1], 3.0), lambda p: np.zeros(p.shape[:-1])
    )
    b = KnownSpaceBelief(base, upper, 15.0)
    pts = np.array([[2.5, 4.5, 30.0], [2.5, 4.5, 20.0], [0.5, 0.5, 30.0], [-3.0, 4.5, 30.0]])
    assert b.predicted_speed_limit_mps(pts).tolist() == [15.0, 3.0, 3.0, 3.0]
    assert b.cell_m == 2.0 and b.predicted_nlos(pts).tolist() == [0.0] * 4


@pytest.fixture(scope="module")
def flights(
    tmp_path_factory: pytest.TempPathFactory,
) -> tuple[Scenario, object, dict[str, tuple[Mission, Mission]]]:
    """Every strategy flies the same mission twice: from nothing, then from the first flight's
    map (saved to a file and read back, as the CLI does)."""
    s = small_scenario(1)
    city = build_city(s)
    start, goal = mission_endpoints(s, city)
    out: dict[str, tuple[Mission, Mission]] = {}
    d = tmp_path_factory.mktemp("maps")
    for name in s.mission.strategies:
        first = Mission(s, city, start, goal, name)
        first.result = first.run()  # type: ignore[attr-defined]
        first.map_state().save(d / f"{name}.npz")
        second = Mission(s, city, start, goal, name, prior_map=MapState.load(d / f"{name}.npz"))
        second.result = second.run()  # type: ignore[attr-defined]
        out[name] = (first, second)
    return s, city, out


def test_a_second_flight_is_faster_and_needs_fewer_frames(flights) -> None:
    s, city, out = flights
    for name, (first, second) in out.items():
        assert first.result.arrived and second.result.arrived, name
        # the premise: the map-update rate held the first flight below the UAV's maximum speed
        assert np.all(first.result.trace["speed_limit_mps"] < s.uav.max_speed_mps), name
        t1 = compute_metrics(first.result, city).duration_s
        t2 = compute_metrics(second.result, city).duration_s
        assert t2 < t1, f"{name}: second flight {t2} s, first {t1} s"
        assert second.frames.processed < first.frames.processed, (name, first.frames, second.frames)
        assert first.frames.skipped_known == 0  # a first flight knows nothing: every due frame taken


def test_a_reused_missions_invariants_hold(flights) -> None:
    s, city, out = flights
    for name, (_, second) in out.items():
        tr = second.result.trace
        p = tr.positions_m
        assert np.all(city.is_free(p)), f"{name}: inside a building"
        assert np.all(p[:, 2] >= s.uav.min_altitude_m - 1e-6) and np.all(
            p[:, 2] <= s.uav.max_altitude_m + 1e-6
        )
        speed = np.linalg.norm(tr.velocities_mps, axis=1)[:-1]
        limit = tr["speed_limit_mps"]
        assert np.all(speed <= limit[:-1] + SPEED_TOL_MPS), f"{name}: faster than the limit in force"
        assert np.all(limit <= s.uav.max_speed_mps)
        update_limit = np.minimum(s.uav.max_speed_mps, tr["update_rate_hz"] / s.vision.frames_per_m)
        assert np.all(limit >= update_limit - 1e-12)  # the map-update limit holds anywhere
        # faster than the map-update rate allows only where the prior map proves the UAV's cell free
        fast = speed > update_limit[:-1] + 1e-6
        assert fast.any(), name  # the rule did something
        upper = second.prior_map.explored.upper_m
        ix = np.minimum((p[:-1, 0] / city.cell_m).astype(int), city.shape[0] - 1)
        iy = np.minimum((p[:-1, 1] / city.cell_m).astype(int), city.shape[1] - 1)
        assert np.all(p[:-1, 2][fast] > upper[ix, iy][fast]), name


def test_a_second_flight_starts_from_what_the_first_knew(flights) -> None:
    """The second mission starts from the first's final map, and ECAAF from its CSI corrections."""
    _, _, out = flights
    for name, (first, second) in out.items():
        assert second.prior_map == first.map_state(), name
        assert second.prior_map.explored is not second.explored  # the mission works on a copy


def test_ecaaf_starts_from_the_saved_csi_corrections(flights) -> None:
    s, city, out = flights
    first, _ = out["ecaaf"]
    state = first.map_state()
    marked = np.zeros_like(state.csi_nlos_bins)
    marked[:, ::97] = True  # bins of every station, the serving one's among them
    m = Mission(
        s,
        city,
        first.start_m,
        first.goal_m,
        "ecaaf",
        prior_map=dataclasses.replace(state, csi_nlos_bins=marked),
    )
    sticky = m.strategy.radio_map.radio_map.sticky_nlos  # type: ignore[attr-defined]
    assert np.array_equal(sticky[m.serving], marked[m.serving])  # the serving BS's, restored
    assert np.array_equal(m.map_state().csi_nlos_bins, marked)  # and the others' kept for later missions


def test_a_map_of_another_city_is_refused(flights) -> None:
    _, _, out = flights
    first, _ = out["ecaaf"]
    other = small_scenario(2)
    other_city = build_city(other)
    start, goal = mission_endpoints(other, other_city)
    with pytest.raises(InputError, match="another city of the same size"):
        Mission(other, other_city, start, goal, "ecaaf", prior_map=first.map_state())
