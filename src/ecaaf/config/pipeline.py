"""The onboard pipeline sections: camera + SLAM, offloading (online planning: :mod:`ecaaf.config.planning`)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from ecaaf.config._base import Section


class VisionConfig(Section):
    fov_h_deg: float = Field(
        120.0,
        gt=0,
        lt=180,
        description="Horizontal camera field of view, deg (paper Sec. V-A: 120 deg).",
    )
    fov_v_deg: float = Field(
        60.0, gt=0, lt=180, description="Vertical camera field of view, deg (design choice: 60 deg)."
    )
    width_px: int = Field(160, ge=1, le=4096, description="Depth-frame width, rays (design choice: 160).")
    height_px: int = Field(80, ge=1, le=4096, description="Depth-frame height, rays (design choice: 80).")
    max_range_m: float = Field(
        150.0, gt=0, le=2000, description="Depth-camera maximum range, m (design choice: 150 m)."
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


DownlinkModel = Literal["threshold", "fading"]


class OffloadConfig(Section):
    edge_processing_s: float = Field(
        0.0, ge=0, le=10, description="Edge SLAM processing time per frame, s (paper: ignored, 0)."
    )
    downlink_sinr_threshold_db: float = Field(
        -5.0,
        ge=-30,
        le=30,
        description=("Threshold model: downlink SINR below which a feature message is lost, dB (assumed)."),
    )
    downlink_model: DownlinkModel = Field(
        "fading",
        description=(
            "How a feature message crosses the downlink (ecaaf.offload.delivery): 'fading' (default) ="
            " per-attempt outage over a block-fading downlink (Rician K = radio.los_rician_k_db in LoS,"
            " Rayleigh in NLoS) with HARQ retransmissions within downlink_deadline_s, the paper's reading"
            " (Sec. IV-B: a missing downlink message lowers the update rate; Sec. V-B: the degraded"
            " downlink 'leads to extra delays'); 'threshold' = lost when the step's SINR is below"
            " downlink_sinr_threshold_db, delivered in B / C_dn otherwise (the v1 model)."
        ),
    )
    downlink_slot_s: float = Field(
        0.1,
        gt=0,
        le=10,
        description=(
            "Fading model: slot of one transmission attempt, s; an attempt fails when"
            " W T log2(1 + SINR |h|^2) < B (design choice: 0.1 s, so that without fading a 0.4 Mbit"
            " message over 10 MHz needs 2^0.4 - 1 = -4.9 dB, the threshold model's -5 dB)."
        ),
    )
    downlink_max_retransmissions: int = Field(
        3,
        ge=0,
        le=16,
        description=(
            "Fading model: retransmissions after a failed attempt, each one more slot of delay"
            " (assumed: 4 transmissions in all, a common LTE/NR downlink HARQ setting)."
        ),
    )
    downlink_deadline_s: float = Field(
        0.4,
        gt=0,
        le=60,
        description=(
            "Fading model: deadline of a feature message from the start of its downlink transfer, s;"
            " only attempts that end by then are made (design choice: (1 + 3) x 0.1 s, all attempts)."
        ),
    )
    predicted_message_bits: float = Field(
        4.0e5,
        gt=0,
        le=1e9,
        description=(
            "Fading model: feature-message size assumed before the first message and by the strategies'"
            " speed prediction, bit (design choice: the case study's median message, ~0.4 Mbit)."
        ),
    )
    local_frame_rate_hz: float = Field(
        6.0,
        gt=0,
        le=1000,
        description="Onboard SLAM frame rate, frames/s (assumed; paper: local mode is slower).",
    )

    @model_validator(mode="after")
    def _deadline_holds_a_slot(self) -> OffloadConfig:
        if self.downlink_deadline_s + 1e-9 < self.downlink_slot_s:
            raise ValueError(
                f"downlink_deadline_s = {self.downlink_deadline_s} s must be at least downlink_slot_s ="
                f" {self.downlink_slot_s} s (one attempt; allowed: downlink_slot_s <= downlink_deadline_s"
                " <= 60 s)"
            )
        return self
