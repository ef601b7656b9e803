"""The study sections: one mission (time step, endpoints, strategies) and the campaign."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator, model_validator

from ecaaf.config._base import Section


class MissionConfig(Section):
    dt_s: float = Field(0.1, gt=0, le=5, description="Simulation time step, s (design choice: 0.1 s).")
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

    @field_validator("strategies")
    @classmethod
    def _distinct(cls, names: list[str]) -> list[str]:
        for k, name in enumerate(names):
            if not name.strip():
                raise ValueError(f"strategy {k} has an empty name")
            if name in names[:k]:
                raise ValueError(f"strategy {name!r} is listed twice")
        return names


class CampaignConfig(Section):
    tests: int = Field(20, ge=1, le=100_000, description="Monte Carlo tests (paper Sec. V-B: 20).")
    distance_min_m: float = Field(
        200.0, gt=0, le=10_000, description="Shortest start-destination distance, m (paper: 200 m)."
    )
    distance_max_m: float = Field(
        400.0, gt=0, le=10_000, description="Longest start-destination distance, m (paper: 400 m)."
    )
    missions_per_city: int = Field(
        1,
        ge=1,
        le=20,
        description="Missions flown in sequence in each city, each strategy's starting from its previous "
        "mission's map (map reuse, docs/map-reuse.md): test i is mission i % N of city i // N. "
        "1 = the paper's campaign: one mission per city, from nothing.",
    )

    @model_validator(mode="after")
    def _check(self) -> CampaignConfig:
        if self.distance_min_m > self.distance_max_m:
            raise ValueError(
                f"distance_min_m ({self.distance_min_m}) exceeds distance_max_m ({self.distance_max_m})"
            )
        return self
