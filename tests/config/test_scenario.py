"""Scenario config: paper defaults, TOML round trip, one-line validation errors."""

import math

import pytest

from ecaaf.config import (
    ITU_P1410_STATISTICS,
    Scenario,
    dump_scenario,
    load_scenario,
    scenario_from_dict,
    scenario_to_toml,
)
from ecaaf.errors import ConfigError


def test_defaults_are_the_paper_case_study() -> None:
    s = Scenario()
    assert (s.area.size_x_m, s.area.size_y_m, s.area.cell_m) == (400.0, 400.0, 1.0)
    assert s.city.height_scale_m == 35.0
    assert (s.city.built_up_fraction, s.city.buildings_per_km2) == ITU_P1410_STATISTICS["dense_urban"][:2]
    assert s.stations.count == 3 and s.stations.height_m == 25.0
    assert s.uav.max_speed_mps == 15.0 and s.uav.max_altitude_m == 50.0 and s.uav.tx_power_dbm == 30.0
    assert s.vision.frames_per_m == 2.0 and s.vision.frame_bits == 1e6 and s.vision.fov_h_deg == 120.0
    assert s.planning.horizon_s == 10.0
    assert s.mission.start_dest_distance_m == 320.0
    assert s.campaign.tests == 20


def test_itu_building_width_and_street() -> None:
    c = Scenario().city
    assert c.building_width_m == pytest.approx(1000 * math.sqrt(0.5 / 300), rel=1e-12)
    assert c.building_width_m == pytest.approx(40.82, abs=0.005)
    assert c.street_width_m == pytest.approx(16.91, abs=0.005)


def test_toml_round_trip(tmp_path) -> None:
    s = Scenario(seed=7)
    s.stations.positions_m = [(10.0, 20.0), (200.0, 210.0), (390.0, 5.0)]
    s.mission.start_m = (8.0, 9.0)
    path = tmp_path / "s.toml"
    dump_scenario(s, path)
    back = load_scenario(path)
    assert back == s
    assert scenario_to_toml(back) == scenario_to_toml(s)


def test_partial_file_takes_defaults(tmp_path) -> None:
    path = tmp_path / "p.toml"
    path.write_text("seed = 3\n[uav]\nmax_speed_mps = 12.0\n")
    s = load_scenario(path)
    assert s.seed == 3 and s.uav.max_speed_mps == 12.0 and s.uav.max_altitude_m == 50.0


@pytest.mark.parametrize(
    ("data", "expected"),
    [
        (
            {"uav": {"max_speed_mps": -3}},
            "uav.max_speed_mps: Input should be greater than 0 (got -3); allowed: (0, 100]",
        ),
        ({"uav": {"max_altitude_m": 0}}, "uav.max_altitude_m"),
        ({"city": {"environment": "jungle"}}, "'suburban', 'urban', 'dense_urban', 'high_rise_urban'"),
        ({"uav": {"max_speed_mps": "fast"}}, "uav.max_speed_mps: Input should be a valid number"),
        ({"stations": {"positions_m": [[500, 10], [1, 1], [2, 2]]}}, "outside the area"),
        ({"stations": {"count": 2, "positions_m": [[1, 1]]}}, "positions_m has 1 entries but count is 2"),
        ({"uav": {"max_sped_mps": 3}}, "uav.max_sped_mps: Extra inputs are not permitted"),
        ({"area": {"cell_m": 0.7}}, "whole number of cells"),
        ({"radiomap": {"z_max_m": 60}}, "exceeds uav.max_altitude_m"),
        ({"city": {"height_min_m": 60, "height_max_m": 50}}, "height_min_m"),
        ({"uav": {"antenna": "sideways"}}, "uav.antenna: Input should be 'isotropic', 'nadir' or 'aimed'"),
        (
            {"uav": {"aimed_beamwidth_deg": 5}},
            "uav.aimed_beamwidth_deg: Input should be greater than or equal to 20 (got 5); allowed: [20, 110]",
        ),
        (
            {"uav": {"aimed_side_lobe_db": 70}},
            "uav.aimed_side_lobe_db: Input should be less than or equal to 60",
        ),
        (
            {"radio": {"non_serving_cell_load": 1.5}},
            "radio.non_serving_cell_load: Input should be less than or equal to 1 (got 1.5); allowed: [0, 1]",
        ),
        ({"radio": {"non_serving_cell_load": -0.1}}, "radio.non_serving_cell_load"),
    ],
)
def test_validation_errors_name_field_and_range(data, expected) -> None:
    with pytest.raises(ConfigError) as exc:
        scenario_from_dict(data)
    msg = str(exc.value)
    assert expected in msg
    assert "\n" not in msg


def test_bad_toml_and_missing_file(tmp_path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("seed = = 3")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_scenario(bad)
    with pytest.raises(ConfigError, match="not found"):
        load_scenario(tmp_path / "none.toml")


def test_rng_streams_are_independent_and_reproducible() -> None:
    s = Scenario(seed=11)
    a1 = s.rng("city", "heights").random(5)
    _ = s.rng("vision").random(100)
    a2 = s.rng("city", "heights").random(5)
    assert (a1 == a2).all()
    assert not (s.rng("city", "heights").random(5) == s.rng("csi").random(5)).all()
    assert not (Scenario(seed=12).rng("city", "heights").random(5) == a1).all()


def test_keyword_overrides_merge_into_the_files_sections(tmp_path) -> None:
    """``load_scenario(file, mission={...})`` changes the named keys only: the file's other
    ``[mission]`` keys stay (a shallow update silently dropped them)."""
    f = tmp_path / "s.toml"
    f.write_text(
        'seed = 3\n[mission]\nstrategies = ["ecaaf"]\ntime_limit_s = 60.0\n[planning.mpc]\nmax_iter = 30\n'
    )
    s = load_scenario(f, mission={"time_limit_s": 5.0}, planning={"mpc": {"tol": 0.01}})
    assert s.seed == 3 and s.mission.strategies == ["ecaaf"] and s.mission.time_limit_s == 5.0
    assert s.planning.mpc.max_iter == 30 and s.planning.mpc.tol == 0.01


def test_link_model_defaults_are_the_papers_reading_and_say_so() -> None:
    s = Scenario()
    assert s.uav.antenna == "aimed"  # Sec. V-A: "a directional pattern as in [Zeng2019]"
    assert "paper's reading" in type(s.uav).model_fields["antenna"].description
    assert s.offload.downlink_model == "fading"  # Sec. IV-B/V-B: loss and extra delay
    assert "paper's reading" in type(s.offload).model_fields["downlink_model"].description
    # calibrated with the aimed antenna (docs/calibration.md): 5 LTE resource blocks
    assert s.radio.uplink_bandwidth_hz == 5 * 180e3
    assert (s.uav.aimed_beamwidth_deg, s.uav.aimed_side_lobe_db) == (60.0, 30.0)
    assert s.radio.non_serving_cell_load == 1.0  # full buffer


def test_old_antenna_name_reads_as_nadir_and_dumps_the_new_name(tmp_path) -> None:
    path = tmp_path / "a.toml"
    path.write_text('[uav]\nantenna = "directional"\ndirectional_beamwidth_deg = 80.0\n')
    with pytest.warns(DeprecationWarning, match="'isotropic', 'nadir', 'aimed'"):
        s = load_scenario(path)
    assert s.uav.antenna == "nadir" and s.uav.directional_beamwidth_deg == 80.0
    assert 'antenna = "nadir"' in scenario_to_toml(s)
    s.uav.antenna = "aimed"  # assignment is validated too
    with pytest.raises(ValueError, match="'isotropic', 'nadir' or 'aimed'"):
        s.uav.antenna = "up"
