"""The Scenario: one typed, validated, TOML-backed configuration for a whole study.

Defaults reproduce the seed paper's case study (Chen et al., "Edge Computing Assisted
Autonomous Flight for UAV", Sec. V-A) and the standards it cites; every field's
``description`` names its unit and the source of its default. Sources that could not be
confirmed in a primary document are marked *(assumed)*; see ``shared/reference/parameters.md``.

Load with :func:`load_scenario`, dump with :func:`dump_scenario`; validation errors are
turned into one readable line by :func:`describe_validation_error`.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any, Literal

import tomli_w
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from ecaaf.errors import ConfigError

Environment = Literal["suburban", "urban", "dense_urban", "high_rise_urban"]

#: ITU-R P.1410 built-up statistics (alpha, beta /km^2, gamma m) per environment.
ITU_P1410_STATISTICS: dict[str, tuple[float, float, float]] = {
    "suburban": (0.1, 750.0, 8.0),
    "urban": (0.3, 500.0, 15.0),
    "dense_urban": (0.5, 300.0, 20.0),
    "high_rise_urban": (0.5, 300.0, 50.0),
}


class _Section(BaseModel):
    """Strict base: unknown keys are errors (a typo must not silently fall back to a default)."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True, frozen=False)


class AreaConfig(_Section):
    size_x_m: float = Field(
        400.0, gt=0, le=10_000, description="Area extent along x, m (paper Sec. V-A: 400 m)."
    )
    size_y_m: float = Field(
        400.0, gt=0, le=10_000, description="Area extent along y, m (paper Sec. V-A: 400 m)."
    )
    cell_m: float = Field(1.0, gt=0, le=20, description="Height-raster cell size, m (design choice: 1 m).")

    @model_validator(mode="after")
    def _whole_cells(self) -> AreaConfig:
        for name, size in (("size_x_m", self.size_x_m), ("size_y_m", self.size_y_m)):
            n = size / self.cell_m
            if abs(n - round(n)) > 1e-9:
                raise ValueError(f"{name} must be a whole number of cells of cell_m={self.cell_m}")
        return self


class CityConfig(_Section):
    source: Literal["manhattan", "geojson"] = Field(
        "manhattan",
        description="'manhattan' = procedural grid; 'geojson' = footprints from geojson_path.",
    )
    geojson_path: str | None = Field(
        None, description="GeoJSON FeatureCollection of building polygons (source='geojson')."
    )
    geojson_height_property: str = Field(
        "height", min_length=1, description="Feature property holding the height, m."
    )
    environment: Environment = Field(
        "dense_urban",
        description="ITU-R P.1410 environment; selects the Al-Hourani LoS parameters of the Baseline (paper Sec. V-A: dense).",
    )
    built_up_fraction: float = Field(
        0.5, gt=0, lt=1, description="alpha: built-up land fraction, 1 (ITU-R P.1410 dense urban)."
    )
    buildings_per_km2: float = Field(
        300.0, gt=0, le=10_000, description="beta: buildings per km^2 (ITU-R P.1410 dense urban)."
    )
    height_scale_m: float = Field(
        35.0,
        gt=0,
        le=500,
        description="gamma: Rayleigh scale of building heights, m (paper Sec. V-A: 35 m).",
    )
    height_min_m: float = Field(5.0, ge=0, le=500, description="Lower clip of building heights, m (assumed).")
    height_max_m: float = Field(
        150.0, gt=0, le=1000, description="Upper clip of building heights, m (assumed)."
    )

    @property
    def building_width_m(self) -> float:
        """W = 1000 sqrt(alpha/beta), m (ITU-R P.1410)."""
        return 1000.0 * math.sqrt(self.built_up_fraction / self.buildings_per_km2)

    @property
    def street_width_m(self) -> float:
        """S = 1000/sqrt(beta) - W, m (ITU-R P.1410)."""
        return 1000.0 / math.sqrt(self.buildings_per_km2) - self.building_width_m

    @model_validator(mode="after")
    def _check(self) -> CityConfig:
        if self.height_min_m >= self.height_max_m:
            raise ValueError(
                f"height_min_m ({self.height_min_m}) must be below height_max_m ({self.height_max_m})"
            )
        if self.source == "geojson" and not self.geojson_path:
            raise ValueError("geojson_path is required when source='geojson'")
        return self


class StationsConfig(_Section):
    count: int = Field(3, ge=1, le=32, description="Number of base stations (paper Sec. V-A: 3).")
    height_m: float = Field(
        25.0, gt=0, le=300, description="BS antenna height above ground, m (paper Sec. V-A: 25 m)."
    )
    placement: Literal["street", "rooftop"] = Field(
        "street",
        description="Default positions snap to the nearest street intersection or rooftop centre.",
    )
    positions_m: list[tuple[float, float]] | None = Field(
        None,
        description="Explicit BS (x, y) positions, m; overrides the default spread (length must equal count).",
    )
    rooftop_mast_m: float = Field(
        3.0, ge=0, le=50, description="Mast above the roof for rooftop BSs, m (assumed)."
    )

    @model_validator(mode="after")
    def _check(self) -> StationsConfig:
        if self.positions_m is not None and len(self.positions_m) != self.count:
            raise ValueError(f"positions_m has {len(self.positions_m)} entries but count is {self.count}")
        return self


class UavConfig(_Section):
    max_speed_mps: float = Field(
        15.0, gt=0, le=100, description="Maximum flying speed, m/s (paper Sec. V-A: 15 m/s)."
    )
    max_accel_mps2: float = Field(
        5.0,
        gt=0,
        le=50,
        description="Maximum acceleration, m/s^2 (assumed, typical quadrotor MPC).",
    )
    max_altitude_m: float = Field(
        50.0, gt=0, le=500, description="Maximum altitude, m (paper Sec. V-A: 50 m)."
    )
    min_altitude_m: float = Field(
        10.0, ge=0, le=500, description="Minimum altitude, m (assumed; radio map's lowest layer)."
    )
    tx_power_dbm: float = Field(
        30.0, ge=-30, le=50, description="UAV transmit power, dBm (paper Sec. V-A: 30 dBm)."
    )
    antenna: Literal["isotropic", "directional"] = Field(
        "isotropic",
        description="UAV antenna: 0 dBi isotropic (TR 36.777 default) or a downward directional pattern.",
    )
    directional_beamwidth_deg: float = Field(
        90.0,
        gt=0,
        le=180,
        description="Half-power beamwidth of the directional UAV antenna, deg (assumed).",
    )
    noise_figure_db: float = Field(
        9.0, ge=0, le=30, description="UAV receiver noise figure, dB (TR 36.814, assumed)."
    )
    start_altitude_m: float = Field(30.0, gt=0, le=500, description="Altitude at mission start, m (assumed).")

    @model_validator(mode="after")
    def _check(self) -> UavConfig:
        if self.min_altitude_m >= self.max_altitude_m:
            raise ValueError(
                f"min_altitude_m ({self.min_altitude_m}) must be below max_altitude_m ({self.max_altitude_m})"
            )
        if not self.min_altitude_m <= self.start_altitude_m <= self.max_altitude_m:
            raise ValueError(
                f"start_altitude_m ({self.start_altitude_m}) must lie in [min_altitude_m, max_altitude_m]"
                f" = [{self.min_altitude_m}, {self.max_altitude_m}]"
            )
        return self


class RadioConfig(_Section):
    carrier_ghz: float = Field(
        2.0, gt=0.5, le=6.0, description="Carrier frequency, GHz (TR 36.777 / 38.901 UMa: 2 GHz)."
    )
    uplink_bandwidth_hz: float = Field(
        1.08e6,
        gt=0,
        le=400e6,
        description=(
            "Uplink bandwidth given to the UAV, Hz: 6 LTE resource blocks x 180 kHz (a 1.4 MHz carrier),"
            " calibrated so case-study capacities span ~5-24 Mbit/s, mean 14.5 (docs/calibration.md)."
        ),
    )
    downlink_bandwidth_hz: float = Field(
        10.0e6, gt=0, le=400e6, description="Downlink bandwidth, Hz (TR 36.814, assumed)."
    )
    noise_psd_dbm_per_hz: float = Field(
        -174.0, ge=-200, le=-100, description="Thermal noise PSD, dBm/Hz (kT at 290 K)."
    )
    bs_noise_figure_db: float = Field(
        5.0, ge=0, le=30, description="BS receiver noise figure, dB (TR 36.814, assumed)."
    )
    bs_tx_power_dbm: float = Field(
        46.0,
        ge=0,
        le=70,
        description="BS transmit power over downlink_bandwidth_hz, dBm (TR 36.814).",
    )
    uplink_interference_margin_db: float = Field(
        0.0,
        ge=0,
        le=40,
        description=(
            "Interference-over-thermal at the serving BS from ground UEs, dB (assumed 0: the paper models"
            " no uplink interference; docs/calibration.md)."
        ),
    )
    bs_element_gain_dbi: float = Field(
        8.0, ge=0, le=20, description="BS element maximum gain, dBi (TR 38.901 Table 7.3-1)."
    )
    bs_elements_vertical: int = Field(
        8, ge=1, le=64, description="Vertical ULA size, elements (Zeng group's UAV setup)."
    )
    bs_downtilt_deg: float = Field(
        10.0, ge=-90, le=90, description="Electrical downtilt, deg (Zeng group's UAV setup)."
    )
    bs_sector_boresights_deg: list[float] = Field(
        default_factory=lambda: [0.0, 120.0, -120.0],
        min_length=1,
        description="Sector boresight azimuths, deg (3 sectors).",
    )
    shadow_fading: bool = Field(
        False, description="Add TR 36.777 log-normal shadow fading to the true channel."
    )
    los_rician_k_db: float = Field(
        15.0,
        ge=-10,
        le=40,
        description="Rician K of LoS fast fading, dB (cellular-UAV literature).",
    )


class CsiConfig(_Section):
    samples: int = Field(32, ge=2, le=100_000, description="CSI samples per LoS inference, 1 (assumed).")
    k_threshold_db: float = Field(
        3.0, ge=-20, le=30, description="K-factor threshold above which a link is declared LoS, dB."
    )


class RadioMapConfig(_Section):
    xy_step_m: float = Field(
        2.0, gt=0, le=50, description="Horizontal radio-map grid step, m (issue 3: 2 m)."
    )
    z_min_m: float = Field(10.0, ge=0, le=500, description="Lowest radio-map layer, m (issue 3: 10 m).")
    z_max_m: float = Field(50.0, gt=0, le=500, description="Highest radio-map layer, m (issue 3: 50 m).")
    z_step_m: float = Field(5.0, gt=0, le=100, description="Vertical radio-map step, m (issue 3: 5 m).")
    nlos_azimuth_bin_deg: float = Field(
        2.0, gt=0, le=90, description="Azimuth bin of sticky CSI-NLoS directions, deg."
    )
    nlos_elevation_bin_deg: float = Field(
        2.0, gt=0, le=90, description="Elevation bin of sticky CSI-NLoS directions, deg."
    )

    @model_validator(mode="after")
    def _check(self) -> RadioMapConfig:
        if self.z_min_m >= self.z_max_m:
            raise ValueError(f"z_min_m ({self.z_min_m}) must be below z_max_m ({self.z_max_m})")
        return self


class VisionConfig(_Section):
    fov_h_deg: float = Field(
        120.0,
        gt=0,
        lt=180,
        description="Horizontal camera field of view, deg (paper Sec. V-A: 120 deg).",
    )
    fov_v_deg: float = Field(
        60.0, gt=0, lt=180, description="Vertical camera field of view, deg (issue 4: 60 deg)."
    )
    width_px: int = Field(160, ge=1, le=4096, description="Depth-frame width, rays (issue 4: 160).")
    height_px: int = Field(80, ge=1, le=4096, description="Depth-frame height, rays (issue 4: 80).")
    max_range_m: float = Field(
        150.0, gt=0, le=2000, description="Depth-camera maximum range, m (issue 4: 150 m)."
    )
    pitch_deg: float = Field(
        -20.0, ge=-90, le=90, description="Camera pitch below the horizon, deg (assumed)."
    )
    frames_per_m: float = Field(
        2.0,
        gt=0,
        le=100,
        description="SLAM frames needed per metre flown, 1/m (paper Sec. V-A: 2).",
    )
    frame_bits: float = Field(
        1.0e6,
        gt=0,
        le=1e9,
        description="Size of one offloaded frame, bit (paper Sec. IV-B: 1 Mbit).",
    )
    pose_noise_m: float = Field(0.0, ge=0, le=50, description="Edge SLAM localisation noise (1-sigma), m.")
    local_pose_noise_m: float = Field(
        0.5, ge=0, le=50, description="Onboard SLAM localisation noise (1-sigma), m (assumed)."
    )
    local_max_range_m: float = Field(
        60.0, gt=0, le=2000, description="Onboard SLAM usable depth range, m (assumed, inferior)."
    )
    local_decimation: int = Field(
        2,
        ge=1,
        le=64,
        description="Onboard SLAM keeps every n-th ray per axis (assumed, inferior).",
    )

    @model_validator(mode="after")
    def _elevations_inside_vertical(self) -> VisionConfig:
        # the az/el ray grid (ecaaf.vision.camera) needs every ray strictly inside (-90, 90) deg
        if abs(self.pitch_deg) + self.fov_v_deg / 2.0 >= 90.0:
            raise ValueError(
                f"|pitch_deg| + fov_v_deg/2 = {abs(self.pitch_deg) + self.fov_v_deg / 2.0} deg must stay"
                " below 90 deg (rays beyond the vertical are not supported)"
            )
        return self


class OffloadConfig(_Section):
    edge_processing_s: float = Field(
        0.0, ge=0, le=10, description="Edge SLAM processing time per frame, s (paper: ignored, 0)."
    )
    downlink_sinr_threshold_db: float = Field(
        -5.0,
        ge=-30,
        le=30,
        description="Downlink SINR below which a feature message is lost, dB (assumed).",
    )
    local_frame_rate_hz: float = Field(
        6.0,
        gt=0,
        le=1000,
        description="Onboard SLAM frame rate, frames/s (assumed; paper: local mode is slower).",
    )


class PlanningConfig(_Section):
    horizon_s: float = Field(
        10.0, gt=0, le=120, description="MPC planning horizon, s (paper Sec. V-A: 10 s)."
    )
    dt_s: float = Field(0.5, gt=0, le=10, description="MPC stage length, s (issue 5: 0.5 s, N = 20).")
    replan_period_s: float = Field(0.5, gt=0, le=10, description="Replanning period, s (issue 5: <= 1 s).")
    safety_margin_m: float = Field(
        3.0, ge=0, le=50, description="Obstacle inflation, m (assumed; covers v*dt/2 tunnelling)."
    )
    nlos_weight: float = Field(
        1.0, ge=0, le=1000, description="Weight of predicted NLoS time against flight time, 1."
    )
    solver_time_budget_s: float = Field(
        0.5, gt=0, le=60, description="Wall-clock budget of one MPC solve, s."
    )
    enforce_time_budget: bool = Field(
        False,
        description="Treat a solve over solver_time_budget_s as a failure (fallback). Off by default: wall time "
        "depends on the machine, and a simulated study must give the same result for the same seed.",
    )

    @model_validator(mode="after")
    def _check(self) -> PlanningConfig:
        if self.dt_s > self.horizon_s:
            raise ValueError(f"dt_s ({self.dt_s}) must not exceed horizon_s ({self.horizon_s})")
        return self

    @property
    def stages(self) -> int:
        """Number of MPC stages N = horizon / dt."""
        return max(1, round(self.horizon_s / self.dt_s))


class MissionConfig(_Section):
    dt_s: float = Field(0.1, gt=0, le=5, description="Simulation time step, s (issue 6: 0.1 s).")
    time_limit_s: float = Field(900.0, gt=0, le=100_000, description="Mission time limit, s.")
    goal_tolerance_m: float = Field(
        3.0, gt=0, le=100, description="Arrival tolerance around the destination, m."
    )
    mapping_frame_rate_hz: float = Field(
        2.0,
        gt=0,
        le=100,
        description="Frames actually rendered and fused per second, at most the achievable rate (which alone sets the speed limit).",
    )
    start_dest_distance_m: float = Field(
        320.0,
        gt=0,
        le=10_000,
        description="Case-study start-destination distance, m (paper: 320 m).",
    )
    start_m: tuple[float, float] | None = Field(
        None, description="Explicit start (x, y), m; default: drawn from the seed."
    )
    destination_m: tuple[float, float] | None = Field(None, description="Explicit destination (x, y), m.")
    serving_bs: Literal["strongest_at_start", "nearest_to_start", "nearest_to_midpoint"] = Field(
        "nearest_to_midpoint",
        description="Rule that picks the one serving BS for the whole mission.",
    )
    strategies: list[str] = Field(
        default_factory=lambda: ["baseline", "ecaaf", "globemap"],
        min_length=1,
        description="Planner strategies, by name.",
    )


class CampaignConfig(_Section):
    tests: int = Field(20, ge=1, le=100_000, description="Monte Carlo tests (paper Sec. V-B: 20).")
    distance_min_m: float = Field(
        200.0, gt=0, le=10_000, description="Shortest start-destination distance, m (paper: 200 m)."
    )
    distance_max_m: float = Field(
        400.0, gt=0, le=10_000, description="Longest start-destination distance, m (paper: 400 m)."
    )

    @model_validator(mode="after")
    def _check(self) -> CampaignConfig:
        if self.distance_min_m > self.distance_max_m:
            raise ValueError(
                f"distance_min_m ({self.distance_min_m}) exceeds distance_max_m ({self.distance_max_m})"
            )
        return self


class Scenario(_Section):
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
        "" if first["type"] in ("missing", "value_error") or isinstance(got, dict) else f" (got {got!r})"
    )
    return f"{loc}: {msg}{got_txt}" + (f"; allowed: {allowed}" if allowed else "")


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
    if typing.get_origin(info.annotation) is Literal:
        return ", ".join(repr(a) for a in typing.get_args(info.annotation))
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


def load_scenario(path: str | Path | None = None, **overrides: Any) -> Scenario:
    """Load a TOML file (missing keys take the paper's defaults); ``None`` gives the defaults."""
    data: dict[str, Any] = {}
    if path is not None:
        p = Path(path)
        if not p.is_file():
            raise ConfigError(f"config file not found: {p}")
        try:
            data = tomllib.loads(p.read_text(encoding="utf-8"))
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
            raise ConfigError(f"{p}: not valid TOML: {err}") from None
    data.update({k: v for k, v in overrides.items() if v is not None})
    return scenario_from_dict(data)


def scenario_to_toml(scenario: Scenario) -> str:
    """TOML text of the resolved scenario (fields that are None are omitted: TOML has no null)."""
    return tomli_w.dumps(scenario.model_dump(mode="json", exclude_none=True))


def dump_scenario(scenario: Scenario, path: str | Path) -> None:
    from ecaaf.io import atomic_write_text

    atomic_write_text(Path(path), scenario_to_toml(scenario))
