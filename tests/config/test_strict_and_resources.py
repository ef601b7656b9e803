"""Strict scalar types in the Scenario, distinct strategy names, and the memory estimate checked
against the arrays it counts."""

from __future__ import annotations

import math
import tracemalloc

import pytest
from pydantic import ValidationError

from ecaaf.config import Scenario, scenario_from_dict
from ecaaf.config.resources import (
    FIELD_BYTES_PER_CELL,
    RASTER_BYTES_PER_CELL,
    axis_points,
    check_scenario_memory,
    estimate_mission_memory,
    memory_cap_bytes,
    set_memory_cap_gib,
)
from ecaaf.errors import ConfigError, InputError


@pytest.mark.parametrize(
    ("data", "message"),
    [
        # the example: `max_speed_mps = true` read as 1.0 m/s and was "valid"
        (
            {"uav": {"max_speed_mps": True}},
            "uav.max_speed_mps: Input should be a valid number, not a boolean",
        ),
        ({"uav": {"max_speed_mps": "15"}}, "uav.max_speed_mps: Input should be a valid number, not a string"),
        ({"campaign": {"tests": False}}, "campaign.tests: Input should be a valid number, not a boolean"),
        ({"seed": True}, "seed: Input should be a valid number, not a boolean"),
        (
            {"mission": {"start_m": [True, 5.0]}},
            "mission.start_m: Input should be a valid number, not a boolean",
        ),
        ({"stations": {"count": 3, "positions_m": [[1, 1], [2, "2"], [3, 3]]}}, "not a string"),
        ({"radio": {"shadow_fading": 1}}, "radio.shadow_fading: Input should be a valid boolean"),
        ({"radio": {"shadow_fading": "yes"}}, "radio.shadow_fading: Input should be a valid boolean"),
        ({"planning": {"field": {"field_nlos_weight": True}}}, "not a boolean"),
    ],
)
def test_a_value_of_the_wrong_scalar_type_is_refused(data: dict, message: str) -> None:
    with pytest.raises(ConfigError) as err:
        scenario_from_dict(data)
    assert message in str(err.value) and "\n" not in str(err.value)


def test_numbers_still_read_as_numbers() -> None:
    s = scenario_from_dict(
        {"uav": {"max_speed_mps": 12}, "planning": {"mpc": {"tol": 1e-6}}, "mission": {"start_m": [10, 20.5]}}
    )
    assert s.uav.max_speed_mps == 12.0 and isinstance(s.uav.max_speed_mps, float)
    assert s.mission.start_m == (10.0, 20.5)
    assert scenario_from_dict({"radio": {"shadow_fading": True}}).radio.shadow_fading is True
    with pytest.raises(ValidationError, match="not a boolean"):  # assignment is checked too
        s.uav.max_speed_mps = True  # type: ignore[assignment]


def test_a_long_bad_value_is_shortened_in_the_one_line() -> None:
    with pytest.raises(ConfigError) as err:
        scenario_from_dict({"mission": {"start_m": [True] * 500}})
    assert len(str(err.value)) < 200


@pytest.mark.parametrize(
    ("names", "message"),
    [(["ecaaf", "ecaaf"], "'ecaaf' is listed twice"), (["baseline", " "], "empty name")],
)
def test_strategy_names_are_distinct_and_not_empty(names: list[str], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        scenario_from_dict({"mission": {"strategies": names}})


@pytest.mark.parametrize(
    ("lo", "hi", "step"),
    [(0.0, 400.0, 2.0), (0.0, 401.0, 2.0), (10.0, 50.0, 5.0), (10.0, 52.5, 5.0), (0.0, 7.0, 7.0)],
)
def test_axis_points_count_the_radio_maps_axes(lo: float, hi: float, step: float) -> None:
    from ecaaf.mapping.radiomap.tables import grid_axis

    assert axis_points(lo, hi, step) == grid_axis(lo, hi, step).size


def test_the_field_part_counts_the_planners_grid() -> None:
    from ecaaf.planning.field.grid import FieldGrid

    s = scenario_from_dict(
        {"area": {"size_x_m": 123.0, "size_y_m": 77.0}, "planning": {"field": {"xy_step_m": 5.0}}}
    )
    g = FieldGrid.for_area(
        123.0, 77.0, s.uav.min_altitude_m, s.uav.max_altitude_m, 5.0, s.planning.field.z_step_m
    )
    assert estimate_mission_memory(s).parts["time-to-go field"] == math.prod(g.shape) * FIELD_BYTES_PER_CELL
    assert estimate_mission_memory(s).parts["height rasters"] == 123 * 77 * RASTER_BYTES_PER_CELL


def _radio_map_peak_bytes(s: Scenario) -> int:
    """Peak traced memory of building a radio map of the true city and reading its state."""
    from ecaaf.mapping.explored import ExploredMap
    from ecaaf.mapping.radiomap import RadioMap, comm_link_model
    from ecaaf.world import build_city

    city = build_city(s)
    belief = ExploredMap.from_truth(city.heights_m, city.cell_m)
    link = comm_link_model(s)
    tracemalloc.start()
    try:
        rm = RadioMap.build(belief, city.stations, s, link=link)
        assert rm.state.shape[0] == s.stations.count
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_the_radio_map_estimate_matches_the_memory_it_takes() -> None:
    """Measured (tracemalloc, numpy's allocations) against the estimate of the radio map and of
    the copies of the bounds it keeps, on two grids 4x apart in points."""
    coarse = scenario_from_dict(
        {"area": {"size_x_m": 120.0, "size_y_m": 160.0}, "radiomap": {"xy_step_m": 4.0}}
    )
    fine = scenario_from_dict(
        {"area": {"size_x_m": 120.0, "size_y_m": 160.0}, "radiomap": {"xy_step_m": 2.0}}
    )
    _radio_map_peak_bytes(coarse)  # first build: one-time imports and compilation
    for s in (coarse, fine):
        est = estimate_mission_memory(s).parts["radio map"] + 120 * 160 * 17  # + the map's bounds
        peak = _radio_map_peak_bytes(s)
        assert 0.6 < est / peak < 1.5, (est, peak)


def test_a_scenario_above_the_cap_is_refused_saying_what_it_needs(monkeypatch: pytest.MonkeyPatch) -> None:
    # 1 cm cells on the default 400 m area: 1.6e9 cells, 63 GiB of rasters alone
    s = scenario_from_dict({"area": {"cell_m": 0.01}})
    est = estimate_mission_memory(s)
    assert est.parts["height rasters"] == 40_000**2 * RASTER_BYTES_PER_CELL
    set_memory_cap_gib(8.0)
    try:
        with pytest.raises(InputError) as err:
            check_scenario_memory(s, "the case study", missions=3)
    finally:
        set_memory_cap_gib(None)
    text = str(err.value)
    need = 3 * est.total_bytes / 2**30
    assert need > 3 * 62 and f"would need about {need:.1f} GiB" in text and "cap of 8.0 GiB" in text
    assert "(3 missions at once, each: height rasters 62.6 GiB, radio map" in text and "\n" not in text
    # the default scenario fits a 1 GiB cap with room (its grids take tens of MiB)
    monkeypatch.setenv("ECAAF_MAX_MEMORY_GIB", "1")
    assert memory_cap_bytes() == 2**30
    assert check_scenario_memory(Scenario(), "x").total_bytes < 100 * 2**20
    monkeypatch.setenv("ECAAF_MAX_MEMORY_GIB", "lots")
    with pytest.raises(InputError, match="ECAAF_MAX_MEMORY_GIB must be a number"):
        memory_cap_bytes()
