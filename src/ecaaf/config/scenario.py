"""The Scenario (all sections + the root seed), one-line validation errors, TOML load/dump."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any, Literal

import tomli_w
from pydantic import BaseModel, Field, ValidationError, model_validator

from ecaaf.config._base import Section
from ecaaf.config.faults import FaultsConfig
from ecaaf.config.handover import HandoverConfig
from ecaaf.config.pipeline import OffloadConfig, VisionConfig
from ecaaf.config.planning import PlanningConfig
from ecaaf.config.radio import CsiConfig, RadioConfig, RadioMapConfig
from ecaaf.config.study import CampaignConfig, MissionConfig
from ecaaf.config.world import AreaConfig, CityConfig, StationsConfig, UavConfig
from ecaaf.errors import ConfigError


class Scenario(Section):
    """Everything a study needs; the single seed drives every random draw."""

    seed: int = Field(
        0,
        ge=0,
        le=2**63 - 1,
        description="Root seed; every component spawns its own generator from it.",
    )
    area: AreaConfig = Field(default_factory=AreaConfig)
    city: CityConfig = Field(default_factory=CityConfig)
    stations: StationsConfig = Field(default_factory=StationsConfig)
    uav: UavConfig = Field(default_factory=UavConfig)
    radio: RadioConfig = Field(default_factory=RadioConfig)
    csi: CsiConfig = Field(default_factory=CsiConfig)
    radiomap: RadioMapConfig = Field(default_factory=RadioMapConfig)
    vision: VisionConfig = Field(default_factory=VisionConfig)
    offload: OffloadConfig = Field(default_factory=OffloadConfig)
    planning: PlanningConfig = Field(default_factory=PlanningConfig)
    mission: MissionConfig = Field(default_factory=MissionConfig)
    campaign: CampaignConfig = Field(default_factory=CampaignConfig)
    faults: FaultsConfig = Field(default_factory=FaultsConfig)
    handover: HandoverConfig = Field(default_factory=HandoverConfig)

    @model_validator(mode="after")
    def _cross_checks(self) -> Scenario:
        sx, sy = self.area.size_x_m, self.area.size_y_m
        for i, (x, y) in enumerate(self.stations.positions_m or []):
            if not (0 <= x <= sx and 0 <= y <= sy):
                raise ValueError(
                    f"stations.positions_m[{i}] = ({x}, {y}) lies outside the area [0, {sx}] x [0, {sy}]"
                )
        for name in ("start_m", "destination_m"):
            p = getattr(self.mission, name)
            if p is not None and not (0 <= p[0] <= sx and 0 <= p[1] <= sy):
                raise ValueError(f"mission.{name} = {tuple(p)} lies outside the area [0, {sx}] x [0, {sy}]")
        if self.radiomap.z_max_m > self.uav.max_altitude_m + 1e-9:
            raise ValueError(
                f"radiomap.z_max_m ({self.radiomap.z_max_m}) exceeds uav.max_altitude_m ({self.uav.max_altitude_m})"
            )
        fc = self.planning.field
        if fc.window_m < max(sx, sy):
            reach = self.uav.max_speed_mps * self.planning.horizon_s
            if fc.window_m < 2.0 * reach - 1e-9:
                raise ValueError(
                    f"planning.field.window_m ({fc.window_m}) must be at least 2 x uav.max_speed_mps x "
                    f"planning.horizon_s = {2.0 * reach:g} m where it is smaller than the area: the MPC's "
                    f"stages reach {reach:g} m from the UAV on every side"
                )
            if self.planning.field_solver != "fmm":
                raise ValueError(
                    f"planning.field.window_m ({fc.window_m}) smaller than the area needs "
                    f"planning.field_solver = 'fmm' (the window's edge sources), not '{self.planning.field_solver}'"
                )
        return self

    def rng(self, *path: int | str) -> Any:
        """A numpy Generator for one component, derived from the root seed and a path of names.

        The same (seed, path) always gives the same stream, independent of which other streams
        were drawn before: components never share or reorder each other's randomness.
        """
        import zlib

        import numpy as np

        keys = [zlib.crc32(str(p).encode()) for p in path]
        return np.random.default_rng(np.random.SeedSequence([self.seed, *keys]))


def describe_validation_error(err: ValidationError, model: type[BaseModel] = Scenario) -> str:
    """One readable line for the first error: dotted field name, the problem, the allowed range."""
    first = err.errors()[0]
    loc = ".".join(str(p) for p in first["loc"]) or "<root>"
    msg = first["msg"].removeprefix("Value error, ")
    allowed = _allowed_range(model, [p for p in first["loc"] if isinstance(p, str)])
    got = first.get("input")
    got_txt = (
        ""
        if first["type"] in ("missing", "value_error") or isinstance(got, dict)
        else f" (got {_short_repr(got)})"
    )
    return f"{loc}: {msg}{got_txt}" + (f"; allowed: {allowed}" if allowed else "")


def _short_repr(value: Any, limit: int = 60) -> str:
    try:
        text = repr(value)
    except RecursionError:
        text = f"a {type(value).__name__} nested too deeply"
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _allowed_range(model: type[BaseModel], loc: list[str]) -> str:
    import typing

    import annotated_types as at

    info = None
    current: Any = model
    for name in loc:
        fields = getattr(current, "model_fields", None)
        if not fields or name not in fields:
            return ""
        info = fields[name]
        current = info.annotation
    if info is None:
        return ""
    choices = info.annotation
    if typing.get_origin(choices) is tuple:  # a tuple of choices: each element is one of them
        choices = typing.get_args(choices)[0]
    if typing.get_origin(choices) is Literal:
        return ", ".join(repr(a) for a in typing.get_args(choices))
    lo: Any = None
    hi: Any = None
    lo_open = hi_open = False
    for m in info.metadata:
        if isinstance(m, at.Gt):
            lo, lo_open = m.gt, True
        elif isinstance(m, at.Ge):
            lo, lo_open = m.ge, False
        elif isinstance(m, at.Lt):
            hi, hi_open = m.lt, True
        elif isinstance(m, at.Le):
            hi, hi_open = m.le, False
    if lo is None and hi is None:
        return ""
    left = ("(" if lo_open else "[") + ("-inf" if lo is None else f"{lo}")
    right = ("inf" if hi is None else f"{hi}") + (")" if hi_open else "]")
    return f"{left}, {right}"


def scenario_from_dict(data: dict[str, Any]) -> Scenario:
    """Validate a plain dict; raise :class:`ConfigError` with one readable line."""
    try:
        return Scenario.model_validate(data)
    except ValidationError as err:
        raise ConfigError(describe_validation_error(err)) from None
    except RecursionError:
        raise ConfigError("scenario: a value is nested too deeply to validate") from None


def load_scenario(path: str | Path | None = None, **overrides: Any) -> Scenario:
    """The scenario of a TOML file, with keyword overrides; missing keys take the paper's defaults.

    Args:
        path: a TOML file (sections as in ``ecaaf config show``); None = the built-in defaults
            (the paper's case study).
        **overrides: top-level keys (``seed=7``) or sections as dicts, merged into the file's
            sections key by key (``mission={"time_limit_s": 60.0}`` keeps the file's other
            ``[mission]`` keys); a value of None is ignored.

    Returns:
        The validated :class:`Scenario`.

    Raises:
        ConfigError: a missing or malformed file, an unknown key or a value out of its range
            (the message names the field and the allowed range).
    """
    data: dict[str, Any] = {}
    if path is not None:
        p = Path(path)
        if not p.is_file():
            raise ConfigError(f"config file not found: {p}")
        try:
            data = tomllib.loads(p.read_text(encoding="utf-8"))
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
            raise ConfigError(f"{p}: not valid TOML: {err}") from None
        except RecursionError:
            raise ConfigError(f"{p}: not valid TOML: arrays or tables nested too deeply") from None
        except OSError as err:
            raise ConfigError(f"config file {p}: {err.strerror or err}") from None
    _merge(data, {k: v for k, v in overrides.items() if v is not None})
    return scenario_from_dict(data)


def _merge(into: dict[str, Any], new: dict[str, Any]) -> None:
    """Merge ``new`` into ``into`` in place, tables key by key (TOML's nesting)."""
    for key, value in new.items():
        if isinstance(value, dict) and isinstance(into.get(key), dict):
            _merge(into[key], value)
        else:
            into[key] = value


def scenario_to_toml(scenario: Scenario) -> str:
    """TOML text of the resolved scenario (fields that are None are omitted: TOML has no null)."""
    return tomli_w.dumps(scenario.model_dump(mode="json", exclude_none=True))


def dump_scenario(scenario: Scenario, path: str | Path) -> None:
    from ecaaf.io import atomic_write_text

    atomic_write_text(Path(path), scenario_to_toml(scenario))
