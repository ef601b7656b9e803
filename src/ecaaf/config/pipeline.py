"""The onboard pipeline sections: camera + SLAM, offloading, online planning."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from ecaaf.config._base import _Section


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
    field_solver: Literal["fmm", "skfmm"] = Field(
        "fmm",
        description="Eikonal solver of the time-to-go field: 'fmm' (compiled second-order fast marching) "
        "or 'skfmm' (scikit-fmm's travel_time, the reference; ~2x slower).",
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
