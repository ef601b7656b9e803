"""The planner's and the MPC's constants as Scenario sections: [planning.field], [planning.mpc],
[planning.safety].

The sections must carry exactly the defaults of the planner's own dataclasses (read here at test
time, so a default changed on one side fails), so that a planner built from the Scenario flies
bit-identically to one built with its defaults.
"""

from __future__ import annotations

import dataclasses
import math
import re
import tomllib
import typing

import numpy as np
import pytest

from ecaaf.cli import main
from ecaaf.config import (
    CollisionModel,
    FieldConfig,
    MpcConfig,
    MpcSolver,
    PlanningConfig,
    SafetyConfig,
    Scenario,
    UavConfig,
    WarmStart,
    dump_scenario,
    load_scenario,
    scenario_from_dict,
    scenario_to_toml,
)
from ecaaf.errors import ConfigError
from ecaaf.planning.mpc import MpcSettings
from ecaaf.planning.mpc import settings as mpc_types
from ecaaf.planning.planner import OnlinePlanner

#: OnlinePlanner fields that are not algorithm constants (the mission's inputs, the MPC settings
#: object itself, the planner's counters).
PLANNER_INPUTS = {"planning", "uav", "area_m", "goal_m", "settings", "fallbacks", "history"}
#: Switches that re-ran earlier behaviour, kept out of the Scenario.
PLANNER_HISTORY_SWITCHES = {
    "warm_start_path",
    "face_reselect_retry",
    "retry_reselect_boxes",
    "sticky_cautious",
}
#: MpcSettings fields of the machine, which cannot change a result.
MPC_MACHINE = {"compiler", "cache_dir"}
#: Fields of [planning.mpc] that the planner, not MpcSettings, takes (its retries and stage data).
MPC_SECTION_PLANNER_FIELDS = {"soft_retry_weight", "lse_retry", "current_limit_horizon_s"}

#: Where each constant lives: (section, field) -> (dataclass, field). The names are the same.
MAPPING: dict[tuple[str, str], tuple[type, str]] = {
    **{("field", n): (OnlinePlanner, n) for n in FieldConfig.model_fields},
    **{("safety", n): (OnlinePlanner, n) for n in SafetyConfig.model_fields},
    **{
        ("mpc", n): (OnlinePlanner if n in MPC_SECTION_PLANNER_FIELDS else MpcSettings, n)
        for n in MpcConfig.model_fields
    },
}


def _defaults(cls: type) -> dict[str, object]:
    return {
        f.name: f.default
        for f in dataclasses.fields(cls)
        if f.default is not dataclasses.MISSING  # default_factory fields are inputs/counters
    }


def test_the_planner_takes_no_constant_outside_the_scenario() -> None:
    """The planner's dataclass fields are its inputs only; every constant comes from a section,
    and the MPC's settings share the [planning.mpc] fields (less the planner's retry knobs)."""
    assert {f.name for f in dataclasses.fields(OnlinePlanner)} == PLANNER_INPUTS
    mpc = {f.name for f in dataclasses.fields(MpcSettings)} - MPC_MACHINE
    assert mpc == set(MpcConfig.model_fields) - MPC_SECTION_PLANNER_FIELDS
    names = [n for _, n in MAPPING]
    assert len(names) == len(set(names))  # no constant in two sections
    assert len(names) == 39  # 21 planner + 18 MPC constants
    assert not (set(names) & PLANNER_HISTORY_SWITCHES)


def test_mpc_section_defaults_equal_the_settings_defaults() -> None:
    planning = PlanningConfig()
    defaults = _defaults(MpcSettings)
    for (_, name), (cls, attr) in MAPPING.items():
        if cls is not MpcSettings:
            continue
        ours, theirs = getattr(planning.mpc, name), defaults[attr]
        assert ours == theirs, f"planning.mpc.{name} = {ours!r}, MpcSettings.{attr} = {theirs!r}"
        assert type(ours) is type(theirs), f"planning.mpc.{name}: {type(ours)} vs {type(theirs)}"


def test_mpc_section_builds_the_default_settings() -> None:
    assert MpcSettings.from_config(MpcConfig()) == MpcSettings()
    fields = MpcConfig().model_dump(exclude=MPC_SECTION_PLANNER_FIELDS)
    assert MpcSettings(**fields) == MpcSettings()


#: Where the planner keeps each of its constants once built (so that a value set in the
#: Scenario is shown to reach the algorithm, not just the config).
PLANNER_READS = {
    "xy_step_m": lambda pl: pl.grid.xy_step_m,
    "z_step_m": lambda pl: float(np.max(np.diff(pl.grid.z_m))) if pl.grid.z_m.size > 1 else pl.grid.z_step_m,
    "speed_floor_mps": lambda pl: (pl.fields.speed_floor_mps, pl.horizon.speed_floor_mps),
    "current_limit_horizon_s": lambda pl: pl.horizon.current_limit_horizon_s,
    "stall_window_s": lambda pl: pl.stall.window_s,
    "stall_ground_cell_m": lambda pl: pl.stall.ground_cell_m,
    "soft_retry_weight": lambda pl: pl.soft_problem.settings.soft_collision_weight,
    "lse_retry": lambda pl: pl.retry_problem is not None,
    "fine_reach_radius_m": lambda pl: pl.planning.field.fine_reach_radius_m,
    "coarse_factor": lambda pl: round(pl.fields.coarse_grid.xy_step_m / pl.grid.xy_step_m),
}
PERTURBED = {
    "xy_step_m": 5.0,
    "z_step_m": 8.0,
    "speed_floor_mps": 0.7,
    "field_refresh_every": 3,
    "route_check_m": 300.0,
    "field_vertical_extra_m": 1.5,
    "field_nlos_weight": 0.25,
    "fine_reach_radius_m": 20.0,
    "window_m": 320.0,
    "coarse_factor": 3,
    "coarse_refresh_every": 7,
    "soft_retry_weight": 4.0,
    "lse_retry": False,
    "current_limit_horizon_s": 1.0,
    "cautious_radius_m": 25.0,
    "presume_after_s": 2.0,
    "presume_radius_m": 5.0,
    "stall_window_s": 30.0,
    "stall_ground_cell_m": 5.0,
    "box_window_m": 80.0,
    "box_closing": False,
}


@pytest.mark.parametrize(("section", "name"), [k for k, (cls, _) in MAPPING.items() if cls is OnlinePlanner])
def test_each_planner_constant_reaches_the_planner(section: str, name: str) -> None:
    value = PERTURBED[name]
    planning = PlanningConfig.model_validate({section: {name: value}})
    planner = OnlinePlanner(planning, UavConfig(), (200.0, 200.0), np.array([100.0, 100.0, 30.0]))
    read = PLANNER_READS.get(name, lambda pl: getattr(pl.fields, name))
    got = read(planner)
    assert got == value or got == (value, value), f"planning.{section}.{name} = {value!r} reached as {got!r}"


@pytest.mark.parametrize("name", [n for (_, n), (cls, _) in MAPPING.items() if cls is MpcSettings])
def test_each_mpc_constant_reaches_the_mpc(name: str) -> None:
    default = getattr(MpcConfig(), name)
    value = {
        bool: lambda v: not v,
        int: lambda v: v + 1,
        float: lambda v: v * 0.5 if v else 0.5,
        str: lambda v: {"fatrop": "ipopt", "face": "lse", "retimed": "consistent"}[v],
        tuple: lambda v: ("face", "lse"),
    }[type(default)](default)
    planning = PlanningConfig.model_validate({"mpc": {name: value}})
    planner = OnlinePlanner(planning, UavConfig(), (200.0, 200.0), np.array([100.0, 100.0, 30.0]))
    assert getattr(planner.problem.settings, name) == value


def test_choices_are_the_mpc_choices() -> None:
    assert typing.get_args(MpcSolver) == mpc_types.SOLVERS
    assert typing.get_args(CollisionModel) == mpc_types.COLLISION_MODELS
    assert typing.get_args(WarmStart) == mpc_types.WARM_STARTS


def test_every_field_has_a_description_with_its_source() -> None:
    for section in (FieldConfig, MpcConfig, SafetyConfig):
        for name, info in section.model_fields.items():
            text = info.description or ""
            assert "design choice" in text or "assumed" in text or "paper" in text, (section, name)
            assert "issue" not in text, (section, name)
    for name, info in PlanningConfig.model_fields.items():
        assert "issue" not in (info.description or ""), name


def test_toml_round_trip_of_the_planning_sections(tmp_path) -> None:
    s = Scenario.model_validate(
        {
            "planning": {
                "field": {"xy_step_m": 2.0, "field_refresh_every": 3, "field_nlos_weight": 0.5},
                "mpc": {
                    "accel_weight": 0.1,
                    "solver": "ipopt",
                    "collision_model": "lse",
                    "compile_models": ["face", "lse"],
                    "warm_start": "consistent",
                    "terminal_hover": True,
                    "lse_retry": False,
                },
                "safety": {"cautious_radius_m": 25.0, "box_closing": False},
            }
        }
    )
    path = tmp_path / "s.toml"
    dump_scenario(s, path)
    back = load_scenario(path)
    assert back == s
    assert back.planning.mpc.compile_models == ("face", "lse")
    assert back.planning.field.field_nlos_weight == 0.5
    assert scenario_to_toml(back) == scenario_to_toml(s)
    text = path.read_text()
    for table in ("[planning.field]", "[planning.mpc]", "[planning.safety]"):
        assert table in text


def test_partial_planning_table_takes_defaults(tmp_path) -> None:
    path = tmp_path / "p.toml"
    path.write_text("[planning.mpc]\naccel_weight = 0.1\n[planning.safety]\nstall_window_s = 30\n")
    s = load_scenario(path)
    assert s.planning.mpc.accel_weight == 0.1 and s.planning.safety.stall_window_s == 30.0
    assert s.planning.mpc.max_iter == 40 and s.planning.field == FieldConfig()
    assert s.planning.horizon_s == 10.0


def test_config_show_lists_the_planning_sections(capsys) -> None:
    assert main(["config", "show"]) == 0
    out = capsys.readouterr().out
    for table in ("[planning.field]", "[planning.mpc]", "[planning.safety]"):
        assert table in out
    for section in (FieldConfig, MpcConfig, SafetyConfig):
        for name in section.model_fields:
            if name != "field_nlos_weight":  # unset by default, and TOML has no null
                assert f"\n{name} = " in out, name


@pytest.mark.parametrize(
    ("data", "expected"),
    [
        (
            {"mpc": {"accel_weight": -1}},
            "planning.mpc.accel_weight: Input should be greater than or equal to 0 (got -1); allowed: [0, 1000]",
        ),
        ({"mpc": {"solver": "snopt"}}, "planning.mpc.solver: Input should be 'fatrop' or 'ipopt'"),
        ({"mpc": {"solver": "snopt"}}, "allowed: 'fatrop', 'ipopt'"),
        ({"mpc": {"compile_models": ["face", "qp"]}}, "planning.mpc.compile_models.1"),
        ({"mpc": {"compile_models": ["face", "qp"]}}, "allowed: 'face', 'lse'"),
        ({"mpc": {"warm_start": "cold"}}, "planning.mpc.warm_start"),
        ({"mpc": {"max_iter": 0}}, "planning.mpc.max_iter: Input should be greater than or equal to 1"),
        ({"mpc": {"max_buildings": 65}}, "allowed: [1, 64]"),
        ({"mpc": {"tol": 0}}, "planning.mpc.tol: Input should be greater than 0 (got 0); allowed: (0, 1]"),
        ({"mpc": {"compiler": "clang"}}, "planning.mpc.compiler: Extra inputs are not permitted"),
        ({"mpc": {"cache_dir": "/tmp"}}, "planning.mpc.cache_dir: Extra inputs are not permitted"),
        ({"field": {"field_refresh_every": 0}}, "planning.field.field_refresh_every"),
        ({"field": {"field_refresh_every": 0}}, "allowed: [1, 10000]"),
        (
            {"field": {"field_refresh_every": 2.5}},
            "planning.field.field_refresh_every: Input should be a valid integer",
        ),
        ({"field": {"xy_step_m": 0}}, "planning.field.xy_step_m: Input should be greater than 0"),
        ({"field": {"xy_step_m": math.nan}}, "planning.field.xy_step_m"),
        ({"field": {"route_check_m": math.inf}}, "planning.field.route_check_m"),
        ({"field": {"field_nlos_weight": -0.5}}, "planning.field.field_nlos_weight"),
        ({"field": {"field_nlos_weight": -0.5}}, "allowed: [0, 1000]"),
        ({"safety": {"presume_after_s": 0}}, "planning.safety.presume_after_s"),
        ({"safety": {"presume_after_s": 0}}, "allowed: (0, 100000]"),
        ({"safety": {"stall_windo_s": 3}}, "planning.safety.stall_windo_s: Extra inputs are not permitted"),
        ({"safety": {"sticky_cautious": False}}, "planning.safety.sticky_cautious: Extra inputs"),
        (
            {"safety": {"box_closing": "maybe"}},
            "planning.safety.box_closing: Input should be a valid boolean",
        ),
    ],
)
def test_bad_values_name_the_field_and_its_range(data, expected) -> None:
    with pytest.raises(ConfigError) as exc:
        scenario_from_dict({"planning": data})
    msg = str(exc.value)
    assert expected in msg
    assert "\n" not in msg


def test_assignment_is_validated() -> None:
    s = Scenario()
    with pytest.raises(ValueError, match="max_iter"):
        s.planning.mpc.max_iter = -3


# -- [planning.plus]: the ecaaf-plus explorer's constants ------------------------------------------
@pytest.mark.parametrize(
    ("bad", "field", "allowed"),
    [
        ({"nlos_weight": -1.0}, "planning.plus.nlos_weight", "[0, 1000]"),
        ({"speed_state_strength_s": 0.0}, "planning.plus.speed_state_strength_s", "(0, 10000]"),
        ({"speed_current_radius_m": -5.0}, "planning.plus.speed_current_radius_m", "(0, 1000]"),
        ({"perception_heading_step_deg": 0.0}, "planning.plus.perception_heading_step_deg", "(0, 90]"),
        ({"perception_guard_deg": 91.0}, "planning.plus.perception_guard_deg", "[0, 90]"),
        ({"perception_route_stride_s": 0.0}, "planning.plus.perception_route_stride_s", "(0, 60]"),
        ({"perception_min_gain": -0.1}, "planning.plus.perception_min_gain", "[0, 100]"),
    ],
)
def test_plus_section_rejects_out_of_range_fields(bad: dict[str, float], field: str, allowed: str) -> None:
    with pytest.raises(ConfigError, match=re.escape(field)) as err:
        scenario_from_dict({"planning": {"plus": bad}})
    assert allowed in str(err.value)


@pytest.mark.parametrize("name", ["speed_altitude_edges_m", "speed_distance_edges_m"])
@pytest.mark.parametrize("edges", [[30.0, 20.0], [10.0, 10.0], [10.0, float("inf")], []])
def test_plus_band_edges_must_increase(name: str, edges: list[float]) -> None:
    with pytest.raises(ConfigError, match=name):
        scenario_from_dict({"planning": {"plus": {name: edges}}})


def test_plus_section_defaults_and_round_trip() -> None:
    """Every field has a stated reason (its description names a source or a reason, not only a
    unit), the weight is unset (the paper's planning.nlos_weight) and a TOML round trip keeps the
    section."""
    plus = PlanningConfig().plus
    assert plus.nlos_weight is None
    for name, info in type(plus).model_fields.items():
        assert info.description and len(info.description) > 60, name
    s = scenario_from_dict(
        {"planning": {"plus": {"nlos_weight": 2.0, "speed_distance_edges_m": [40.0, 80.0]}}}
    )
    back = scenario_from_dict(tomllib.loads(scenario_to_toml(s)))
    assert back.planning.plus == s.planning.plus
    assert back.planning.plus.nlos_weight == 2.0
