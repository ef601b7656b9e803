"""The handover decision on measured reference-signal power: layer-3 filter and the A3 event.

- **Measurement** (TS 38.215 SS-RSRP / TS 36.214 RSRP: the power of one reference-signal
  resource element): ``RSRP_b = P_tx - 10 log10(N_sc) + g_b`` dBm, ``N_sc`` the downlink
  subcarriers (bandwidth / 15 kHz) and ``g_b`` the channel gain of BS ``b`` with the UAV's
  beam aimed at it (cell measurements are taken per candidate beam), with the link's fading.
- **Layer-3 filter** (TS 38.331 Sec. 5.5.3.2): ``F_n = (1 - a) F_(n-1) + a M_n``,
  ``a = 1/2^(k/4)``, ``F_1 = M_1``, in dB. The coefficient assumes one sample per 200 ms; at
  another sample period ``dt`` the filter keeps its time characteristics (38.331: "adapt the
  filter such that the time characteristics of the filter are preserved"):
  ``a_dt = 1 - (1 - a)^(dt / 0.2 s)``.
- **A3 event** (TS 38.331 Sec. 5.5.4.4, all cell offsets 0): entering condition
  ``Mn - Hys > Mp + Off``; when it holds for the time-to-trigger the UE reports and the network
  hands it over to the best such neighbour. The held time counts samples: a sample taken at
  ``t_k`` stands for the step ``[t_k, t_k + dt)`` (the mission's zero-order hold), so ``m``
  consecutive samples have held for ``m dt`` and the event fires at the ``m``-th with
  ``m dt >= TTT``. A neighbour's timer stops (and restarts from zero) as soon as its condition
  fails; every timer restarts at a handover.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ecaaf.errors import InputError

FloatArray = NDArray[np.float64]

#: The sample period that TS 38.331's filterCoefficient assumes, s.
L3_REFERENCE_PERIOD_S = 0.2
#: Subcarrier spacing of the reference-signal grid, Hz (LTE / NR numerology 0).
SUBCARRIER_SPACING_HZ = 15e3


def rsrp_dbm(gain_db: FloatArray, tx_power_dbm: float, bandwidth_hz: float) -> FloatArray:
    """Reference-signal received power per BS, dBm: the transmit power per subcarrier plus the
    channel gain (module docstring)."""
    n_sc = bandwidth_hz / SUBCARRIER_SPACING_HZ
    if not n_sc >= 1:
        raise InputError(
            f"downlink bandwidth {bandwidth_hz} Hz holds no {SUBCARRIER_SPACING_HZ:g} Hz subcarrier"
        )
    return np.asarray(tx_power_dbm - 10.0 * math.log10(n_sc) + np.asarray(gain_db, dtype=np.float64))


def l3_filter_weight(filter_coefficient: int, sample_period_s: float) -> float:
    """The weight ``a`` of a new sample in the layer-3 filter at ``sample_period_s``."""
    if filter_coefficient < 0 or not sample_period_s > 0:
        raise InputError("the layer-3 filter needs a coefficient >= 0 and a sample period > 0")
    a = 0.5 ** (filter_coefficient / 4.0)
    return 1.0 - (1.0 - a) ** (sample_period_s / L3_REFERENCE_PERIOD_S)


class A3Handover:
    """The A3 state machine of one UE over ``n_bs`` cells, one sample per ``sample_period_s``.

    :meth:`update` takes the step's measurements (dBm, one per BS), filters them and returns
    the target BS of a handover the event triggers at this sample, or None. The caller applies
    the handover (:meth:`handed_over`) and may suspend evaluation (``evaluate=False``) while the
    UE is not connected (the interruption), during which the filter still runs.
    """

    def __init__(
        self,
        n_bs: int,
        serving: int,
        offset_db: float,
        hysteresis_db: float,
        time_to_trigger_s: float,
        filter_coefficient: int,
        sample_period_s: float,
    ) -> None:
        if not 0 <= serving < n_bs:
            raise InputError(f"serving BS {serving} outside 0..{n_bs - 1}")
        if hysteresis_db < 0 or time_to_trigger_s < 0:
            raise InputError("A3 hysteresis and time-to-trigger must be >= 0")
        self.serving = serving
        self.offset_db, self.hysteresis_db = float(offset_db), float(hysteresis_db)
        self.time_to_trigger_s = float(time_to_trigger_s)
        self.sample_period_s = float(sample_period_s)
        self._a = l3_filter_weight(filter_coefficient, sample_period_s)
        self.filtered_dbm: FloatArray | None = None
        self._held = np.zeros(n_bs, dtype=np.int64)  # consecutive samples each neighbour's condition held

    def update(
        self, measured_dbm: FloatArray, evaluate: bool = True, detected: NDArray[np.bool_] | None = None
    ) -> int | None:
        """Filter this sample and evaluate the event; ``detected``: the cells measured above the
        detection floor (default all), the only handover candidates."""
        m = np.asarray(measured_dbm, dtype=np.float64).reshape(self._held.shape)
        if not np.all(np.isfinite(m)):
            raise InputError("RSRP measurement contains NaN or infinity")
        f = m.copy() if self.filtered_dbm is None else (1.0 - self._a) * self.filtered_dbm + self._a * m
        self.filtered_dbm = f
        if not evaluate:
            self._held[:] = 0
            return None
        entering = f - self.hysteresis_db > f[self.serving] + self.offset_db
        entering[self.serving] = False
        if detected is not None:
            entering &= np.asarray(detected, dtype=bool).reshape(entering.shape)
        self._held = np.where(entering, self._held + 1, 0)
        due = entering & (self._held * self.sample_period_s >= self.time_to_trigger_s - 1e-9)
        if not due.any():
            return None
        # the best of the neighbours whose timers expired (the report lists them by strength)
        return int(np.flatnonzero(due)[np.argmax(f[due])])

    def handed_over(self, target: int) -> None:
        """The UE is now served by ``target``: every timer restarts."""
        if not 0 <= target < self._held.size:
            raise InputError(f"handover target {target} outside 0..{self._held.size - 1}")
        self.serving = target
        self._held[:] = 0
