"""The serving BS during flight (``[handover] mode = "a3"``): measurement, A3 event, interruption.

Per step, before the offloading decision (:mod:`ecaaf.sim.mission`, stage 1):

1. **measure** — the UAV measures every BS's RSRP (:func:`ecaaf.comm.handover.rsrp_dbm`) from
   the *true* channel: the gain of each BS with the UAV's beam aimed at it, the truth's shadow
   fading of the step (when ``radio.shadow_fading``), and the link's small-scale fading (the
   model of :mod:`ecaaf.offload.delivery`: Rician with ``radio.los_rician_k_db`` in LoS,
   Rayleigh in NLoS; one block per BS and step, drawn from ``rng("handover", "fading",
   strategy)``, so every mission is deterministic);
2. **A3** — the layer-3 filtered measurements feed :class:`ecaaf.comm.handover.A3Handover`;
   when it fires at step ``k`` (the measurement report), the handover executes at step
   ``k + 1``: the true link, the edge server and every strategy's link belief move to the
   target BS, and the **interruption** begins;
3. **interruption** — for ``ceil(interruption_time_s / dt)`` steps from the handover the UAV
   has no data connection: no offloading (onboard SLAM, its map-update rate and speed limit),
   and the replies of the old cell's edge server still in flight are lost (the map state is
   onboard, so nothing else is). The A3 event is not evaluated (its timers restart); the
   filter keeps running.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ecaaf.comm.handover import A3Handover, rsrp_dbm
from ecaaf.comm.link import channel_gain_db, gains_or_none, link_parameters
from ecaaf.config import Scenario
from ecaaf.offload.delivery import rician_k_linear
from ecaaf.sim.truth import TrueLink

FloatArray = NDArray[np.float64]


class HandoverControl:
    """The A3 handover of one mission (module docstring); :meth:`step` once per mission step."""

    def __init__(self, scenario: Scenario, bs_xyz_m: FloatArray, serving: int, strategy: str) -> None:
        cfg, dt = scenario.handover, scenario.mission.dt_s
        self.scenario = scenario
        self.bs_xyz_m = np.asarray(bs_xyz_m, dtype=np.float64)
        self.event = A3Handover(
            len(self.bs_xyz_m),
            serving,
            cfg.a3_offset_db,
            cfg.hysteresis_db,
            cfg.time_to_trigger_s,
            cfg.filter_coefficient,
            dt,
        )
        #: Steps of one interruption: the time rounded up to whole steps.
        self.interruption_steps = math.ceil(cfg.interruption_time_s / dt - 1e-9)
        self._own_beam = link_parameters(scenario, None)  # each BS measured through a beam aimed at it
        self._rng = scenario.rng("handover", "fading", strategy)
        self._k_los = rician_k_linear(scenario.radio.los_rician_k_db)
        self._pending: int | None = None  # the target reported at the last step
        self._interrupted_left = 0
        self.handovers = 0
        self.last_rsrp_dbm: FloatArray | None = None
        #: The BSs measured above ``min_rsrp_dbm`` at the last step (heard).
        self.detected = np.zeros(len(self.bs_xyz_m), dtype=bool)

    @property
    def serving(self) -> int:
        return self.event.serving

    def measure_dbm(self, uav_xyz_m: FloatArray, link: TrueLink, shadow_db: FloatArray | None) -> FloatArray:
        """Every BS's RSRP at the UAV this step, dBm (module docstring, 1.)."""
        p = np.asarray(uav_xyz_m, dtype=np.float64).reshape(3)
        gain = gains_or_none(self.bs_xyz_m, p, link.los, self._own_beam)
        if gain is None:  # outside what the kernel takes: the validating path names the problem
            gain = channel_gain_db(
                self.bs_xyz_m, np.broadcast_to(p, self.bs_xyz_m.shape), link.los, self.scenario
            )
        if shadow_db is not None:
            gain = gain - shadow_db
        z = self._rng.standard_normal((len(gain), 2))  # drawn every step, whatever the states
        k = np.where(link.los, self._k_los, 0.0)
        g = ((np.sqrt(2.0 * k) + z[:, 0]) ** 2 + z[:, 1] ** 2) / (2.0 * (k + 1.0))
        fading_db = 10.0 * np.log10(np.maximum(g, 1e-30))
        r = self.scenario.radio
        return rsrp_dbm(gain + fading_db, r.bs_tx_power_dbm, r.downlink_bandwidth_hz)

    def begin_step(self) -> int | None:
        """The handover that executes at this step (the target reported at the last), or None;
        starts its interruption."""
        target, self._pending = self._pending, None
        if target is None:
            return None
        self.event.handed_over(target)
        self.handovers += 1
        self._interrupted_left = self.interruption_steps
        return target

    @property
    def interrupted(self) -> bool:
        """Whether this step lies in a handover interruption (no offloading)."""
        return self._interrupted_left > 0

    def observe(self, uav_xyz_m: FloatArray, link: TrueLink, shadow_db: FloatArray | None) -> None:
        """This step's measurement into the A3 event (suspended while interrupted)."""
        self.last_rsrp_dbm = self.measure_dbm(uav_xyz_m, link, shadow_db)
        self.detected = self.last_rsrp_dbm >= self.scenario.handover.min_rsrp_dbm
        self._pending = self.event.update(self.last_rsrp_dbm, not self.interrupted, self.detected)

    def end_step(self) -> None:
        if self._interrupted_left > 0:
            self._interrupted_left -= 1
