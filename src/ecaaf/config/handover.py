"""The ``[handover]`` section: how the serving BS is chosen during flight.

``mode = "fixed"`` (default) keeps one serving BS for the whole mission, picked by
``mission.serving_bs`` (the paper's case study, Sec. V-A): a scenario without ``[handover]``
flies exactly as before, bit for bit. ``mode = "a3"`` hands the UAV over on the 3GPP A3 event
(TS 38.331 Sec. 5.5.4.4) evaluated on the layer-3 filtered reference-signal power the UAV
measures from every BS (:mod:`ecaaf.sim.handover`).
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator

from ecaaf.config._base import Section

#: TS 38.331 TimeToTrigger (ms0 ... ms5120), s.
TIME_TO_TRIGGER_VALUES_S: tuple[float, ...] = (
    0.0, 0.04, 0.064, 0.08, 0.1, 0.128, 0.16, 0.256, 0.32, 0.48, 0.512, 0.64, 1.024, 1.28, 2.56, 5.12,
)  # fmt: skip
#: TS 38.331 FilterCoefficient (fc0 ... fc19), 1.
FILTER_COEFFICIENT_VALUES: tuple[int, ...] = (0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 13, 15, 17, 19)


class HandoverConfig(Section):
    mode: Literal["fixed", "a3"] = Field(
        "fixed",
        description=(
            "'fixed' (default): one serving BS for the whole mission (mission.serving_bs; the paper's"
            " case study). 'a3': the serving BS follows the A3 event of TS 38.331 Sec. 5.5.4.4 on the"
            " measured reference-signal power of every BS."
        ),
    )
    a3_offset_db: float = Field(
        3.0,
        ge=-15,
        le=15,
        description=(
            "A3 offset Off (a3-Offset), dB: a neighbour must be Off + hysteresis_db better than the"
            " serving BS. Range of TS 38.331 MeasTriggerQuantityOffset (-30..30 in 0.5 dB steps);"
            " default 3 dB, a typical handover margin (assumed; no source checked)."
        ),
    )
    hysteresis_db: float = Field(
        1.0,
        ge=0,
        le=15,
        description=(
            "A3 hysteresis Hys, dB (TS 38.331 Hysteresis: 0..30 in 0.5 dB steps); entering condition"
            " Mn - Hys > Mp + Off. Default 1 dB (assumed, a common setting)."
        ),
    )
    time_to_trigger_s: float = Field(
        0.32,
        ge=0,
        le=5.12,
        description=(
            "Time-to-trigger, s: the entering condition must hold this long (TS 38.331 TimeToTrigger,"
            " one of 0, 0.04, 0.064, 0.08, 0.1, 0.128, 0.16, 0.256, 0.32, 0.48, 0.512, 0.64, 1.024,"
            " 1.28, 2.56, 5.12 s). Held time counts in whole mission steps. Default 0.32 s (assumed,"
            " a common setting)."
        ),
    )
    filter_coefficient: int = Field(
        4,
        ge=0,
        le=19,
        description=(
            "Layer-3 filter coefficient k (TS 38.331 Sec. 5.5.3.2, FilterCoefficient fc0..fc19 of"
            " 0-9, 11, 13, 15, 17, 19): F_n = (1 - a) F_(n-1) + a M_n, a = 1/2^(k/4), for a 200 ms"
            " sample period (rescaled to the mission step so the filter's time constant is kept);"
            " 0 = no filtering. Default fc4, the 38.331 default."
        ),
    )
    interruption_time_s: float = Field(
        0.05,
        ge=0,
        le=5,
        description=(
            "Handover interruption time, s: no data (no offloading) from the handover command until"
            " the UAV is served by the target cell; applied in whole mission steps (rounded up)."
            " Default 50 ms: an LTE intra-frequency handover to a known cell (TS 36.133 Sec. 5.1.2.1;"
            " TR 36.881 Sec. 5.5 evaluates ~49.5 ms) (not checked in the primary document)."
        ),
    )

    min_rsrp_dbm: float = Field(
        -156.0,
        ge=-200,
        le=-30,
        description=(
            "Detection floor of the RSRP measurement, dBm: a BS measured below it is not heard"
            " (no handover target; ECAAF keeps no radio map of it in its link term). Default"
            " -156 dBm, the lowest SS-RSRP reporting value (TS 38.133 Sec. 10.1.6.1) (not checked in"
            " the primary document)."
        ),
    )

    @field_validator("time_to_trigger_s")
    @classmethod
    def _ttt(cls, value: float) -> float:
        if not any(abs(value - v) < 1e-9 for v in TIME_TO_TRIGGER_VALUES_S):
            allowed = ", ".join(f"{v:g}" for v in TIME_TO_TRIGGER_VALUES_S)
            raise ValueError(f"time_to_trigger_s must be a TS 38.331 TimeToTrigger value ({allowed} s)")
        return value

    @field_validator("filter_coefficient")
    @classmethod
    def _fc(cls, value: int) -> int:
        if value not in FILTER_COEFFICIENT_VALUES:
            allowed = ", ".join(str(v) for v in FILTER_COEFFICIENT_VALUES)
            raise ValueError(f"filter_coefficient must be a TS 38.331 FilterCoefficient ({allowed})")
        return value

    @field_validator("a3_offset_db", "hysteresis_db")
    @classmethod
    def _half_db(cls, value: float) -> float:
        if abs(value * 2 - round(value * 2)) > 1e-9:
            raise ValueError("must be a multiple of 0.5 dB (TS 38.331 signals it in 0.5 dB steps)")
        return value
