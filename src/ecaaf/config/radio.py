"""The radio sections: link budget and channel, CSI-based LoS inference, radio-map grid."""

from __future__ import annotations

from pydantic import Field, model_validator

from ecaaf.config._base import Section


class RadioConfig(Section):
    carrier_ghz: float = Field(
        2.0, gt=0.5, le=6.0, description="Carrier frequency, GHz (TR 36.777 / 38.901 UMa: 2 GHz)."
    )
    uplink_bandwidth_hz: float = Field(
        0.9e6,
        gt=0,
        le=400e6,
        description=(
            "Uplink bandwidth given to the UAV, Hz: 5 LTE resource blocks x 180 kHz, calibrated with the"
            " aimed UAV antenna so that capacities over the case-study area span ~8-23 Mbit/s, mean 15.4"
            " (the paper's 13.6-16.8 Mbit/s; docs/calibration.md)."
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
        description=(
            "BS transmit power over downlink_bandwidth_hz, dBm (TR 36.814); every BS, the"
            " interferers scaled by non_serving_cell_load."
        ),
    )
    uplink_interference_margin_db: float = Field(
        0.0,
        ge=0,
        le=40,
        description=(
            "Interference-over-thermal at the serving BS from ground UEs of the other cells at full"
            " load, dB (assumed 0: the paper models no uplink interference; docs/calibration.md). At"
            " load eta (non_serving_cell_load) the interference power is eta times the full-load one:"
            " IoT = 10 log10(1 + eta (10^(margin/10) - 1)) dB."
        ),
    )
    non_serving_cell_load: float = Field(
        1.0,
        ge=0,
        le=1,
        description=(
            "Load factor of the non-serving cells: the share of their resources carrying traffic, 1."
            " Scales the downlink interference power and the uplink interference margin; 0 = no"
            " interference (SINR = SNR). Default 1.0 = full buffer, the traffic model of TR 36.814"
            " Annex A's system-level evaluations (and this project's behaviour so far); a partly"
            " loaded network is the realistic case, e.g. 0.5, the network loading factor ITU-R"
            " M.2292 gives IMT macro cells for interference studies (not checked in the primary"
            " document)."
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


class CsiConfig(Section):
    samples: int = Field(32, ge=2, le=100_000, description="CSI samples per LoS inference, 1 (assumed).")
    k_threshold_db: float = Field(
        3.0, ge=-20, le=30, description="K-factor threshold above which a link is declared LoS, dB."
    )


class RadioMapConfig(Section):
    xy_step_m: float = Field(
        2.0, gt=0, le=50, description="Horizontal radio-map grid step, m (design choice: 2 m)."
    )
    z_min_m: float = Field(10.0, ge=0, le=500, description="Lowest radio-map layer, m (design choice: 10 m).")
    z_max_m: float = Field(
        50.0, gt=0, le=500, description="Highest radio-map layer, m (design choice: 50 m)."
    )
    z_step_m: float = Field(5.0, gt=0, le=100, description="Vertical radio-map step, m (design choice: 5 m).")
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
