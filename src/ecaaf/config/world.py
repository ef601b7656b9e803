"""The world sections: area, procedural city, base stations, UAV platform."""

from __future__ import annotations

import math
import warnings
from typing import Literal

from pydantic import Field, field_validator, model_validator

from ecaaf.config._base import Environment, Section


class AreaConfig(Section):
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


class CityConfig(Section):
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


class StationsConfig(Section):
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


class UavConfig(Section):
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
    antenna: Literal["isotropic", "nadir", "aimed"] = Field(
        "aimed",
        description=(
            "UAV antenna pattern (ecaaf.comm.antenna): 'aimed' (default) = the TR 38.901 Table 7.3-1"
            " element pattern (aimed_beamwidth_deg, aimed_side_lobe_db) rotated to point at the serving"
            " BS on uplink and downlink, interferers seen off boresight -- the paper's reading (Sec."
            " V-A: 'The UAV antenna adopts a directional pattern as in [Zeng2019]');"
            " 'isotropic' = 0 dBi (TR 36.777's aerial-UE default); 'nadir' = a 3GPP-style parabolic"
            " lobe looking straight down (directional_beamwidth_deg, normalised to 0 dBi mean)."
            " 'directional' is read as 'nadir' (deprecated name)."
        ),
    )
    directional_beamwidth_deg: float = Field(
        90.0,
        gt=0,
        le=180,
        description="Half-power beamwidth of the 'nadir' UAV antenna, deg (assumed).",
    )
    aimed_beamwidth_deg: float = Field(
        60.0,
        ge=20,
        le=110,
        description=(
            "Half-power beamwidth of the 'aimed' UAV antenna in both cuts, deg (assumed; the paper"
            " gives none). Peak gain by Kraus's rule 10 log10(41253/HPBW^2) dBi (Balanis, Antenna"
            " Theory, Sec. 2.6): 10.6 dBi at 60 deg; the range keeps that rule within 1 dB of a"
            " lossless pattern."
        ),
    )
    aimed_side_lobe_db: float = Field(
        30.0,
        ge=10,
        le=60,
        description=(
            "Side-lobe floor of the 'aimed' UAV antenna below its peak, dB (SLA_V = A_m of TR 38.901"
            " Table 7.3-1: 30 dB)."
        ),
    )
    noise_figure_db: float = Field(
        9.0, ge=0, le=30, description="UAV receiver noise figure, dB (TR 36.814, assumed)."
    )
    start_altitude_m: float = Field(30.0, gt=0, le=500, description="Altitude at mission start, m (assumed).")

    @field_validator("antenna", mode="before")
    @classmethod
    def _renamed_antenna(cls, value: object) -> object:
        """The nadir pattern's old name, 'directional', still reads as 'nadir'."""
        if value == "directional":
            warnings.warn(
                "uav.antenna = 'directional' is deprecated: it is the downward 'nadir' pattern"
                " (the values are 'isotropic', 'nadir', 'aimed')",
                DeprecationWarning,
                stacklevel=2,
            )
            return "nadir"
        return value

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
