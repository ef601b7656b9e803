"""The true channel: what the UAV's link really carries at its actual position (paper Fig. 4, top).

Link states come from exact ray tests through the *true* city (``geometry.los.true_los``);
channel gains from the TR 36.777 UMa-AV path loss, the 3GPP BS sector antenna and the UAV
antenna (``comm.link.channel_gain_db``; an ``aimed`` UAV antenna points at the serving BS, so
the interferers are seen off its boresight); optional log-normal shadow fading (TR 36.777 sigma per
state and height) when ``radio.shadow_fading`` is set. The uplink goes to the one serving BS;
on the downlink the other BSs are co-channel interferers (paper Sec. V-B: "the degraded downlink
leads to extra delays and a lower flying speed").

Nothing here is visible to the planner's belief except through CSI reports (ECAAF) or on
purpose (GlobeMap).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ecaaf.comm.link import (
    channel_gain_db,
    downlink_noise_mw,
    gains_or_none,
    link_parameters,
    unchecked_downlink_sinr_db,
    unchecked_shannon_capacity_bps,
    unchecked_uplink_snr_db,
    uplink_noise_dbm,
)
from ecaaf.comm.pathloss import draw_shadow_fading_db
from ecaaf.config import Scenario
from ecaaf.errors import InputError
from ecaaf.geometry.los import LOS, SERIAL_SEGMENTS, segment_states_prepared, true_los
from ecaaf.geometry.traversal import segment_states_parallel, segment_states_serial
from ecaaf.geometry.traversal_aids import BLOCK_CELLS, NO_FREE, TraversalAids, block_maxima
from ecaaf.world.city import City


@dataclass(frozen=True)
class TrueLink:
    """The true link at one position; per-BS arrays are indexed by ``BaseStation.index``."""

    los: NDArray[np.bool_]  # (n_bs,)
    gain_db: NDArray[np.float64]  # (n_bs,) channel gain incl. antennas (and shadowing)
    uplink_bps: float  # to the serving BS
    downlink_sinr_db: float  # at the UAV, serving BS vs the others
    downlink_bps: float


class TrueChannel:
    def __init__(
        self, scenario: Scenario, city: City, serving_bs: int, rng: np.random.Generator | None = None
    ) -> None:
        if not city.stations:
            raise InputError("the city has no base station")
        if not 0 <= serving_bs < len(city.stations):
            raise InputError(f"serving BS index {serving_bs} outside 0..{len(city.stations) - 1}")
        self.scenario, self.city = scenario, city
        self.bs_xyz = np.stack([b.position_m for b in city.stations])
        #: The shadow fading (dB, per BS) of the last :meth:`link`; None without shadow fading.
        self.last_shadow_db: NDArray[np.float64] | None = None
        self._rng = rng if rng is not None else scenario.rng("truth", "shadowing")
        h = np.ascontiguousarray(city.heights_m, dtype=np.float64)
        self._heights = h
        self._bmax = block_maxima(h, h, BLOCK_CELLS)[0]  # the city is static: prepare once
        # ... and so are the BSs: the traversal's inputs that segment_states_prepared checks and
        # packs at every call (a third of a step's link), checked and packed here once
        no_fine = np.zeros((1, 1))
        self._aids = TraversalAids(self._bmax, self._bmax, BLOCK_CELLS, no_fine, no_fine, 0, NO_FREE, 0)
        self._bs_rows = np.ascontiguousarray(self.bs_xyz, dtype=np.float64)
        self._bs_valid = bool(np.all(np.isfinite(self._bs_rows)) and self._bs_rows[:, 2].min() >= 0.0)
        n = len(self.bs_xyz)
        self._segment_kernel = segment_states_serial if n < SERIAL_SEGMENTS else segment_states_parallel
        # per-step link budget terms that depend on the configuration only, computed once with
        # the comm functions themselves (so every step does the same arithmetic as calling them)
        r = scenario.radio
        self._ul_noise_dbm = uplink_noise_dbm(scenario)
        self._dl_noise_mw = downlink_noise_mw(scenario)
        self._ul_bandwidth_hz = np.asarray(r.uplink_bandwidth_hz, dtype=np.float64)
        self._dl_bandwidth_hz = np.asarray(r.downlink_bandwidth_hz, dtype=np.float64)
        self.set_serving(serving_bs)

    def set_serving(self, serving_bs: int) -> None:
        """Serve the UAV from BS ``serving_bs`` from the next :meth:`link` on (a handover)."""
        if not 0 <= serving_bs < len(self.bs_xyz):
            raise InputError(f"serving BS index {serving_bs} outside 0..{len(self.bs_xyz) - 1}")
        self.serving = serving_bs
        self._aim = self.bs_xyz[serving_bs]  # where an aimed UAV antenna points: the serving BS
        self._link_par = link_parameters(self.scenario, self._aim)
        self._interferers = np.array([b for b in range(len(self.bs_xyz)) if b != serving_bs], dtype=np.intp)

    def link(self, uav_xyz: NDArray[np.float64]) -> TrueLink:
        p = np.asarray(uav_xyz, dtype=np.float64).reshape(3)
        n = len(self.bs_xyz)
        x, y, z = float(p[0]), float(p[1]), float(p[2])
        if self._bs_valid and math.isfinite(x) and math.isfinite(y) and math.isfinite(z) and z >= 0.0:
            ends = np.empty((n, 3))
            ends[:] = p
            states = np.empty(n, dtype=np.int8)
            self._segment_kernel(
                self._heights, self._heights, float(self.city.cell_m), self._bs_rows, ends, states, self._aids
            )
        else:  # the validating path names the problem
            states = segment_states_prepared(
                self._heights,
                self._heights,
                self.city.cell_m,
                self.bs_xyz,
                np.broadcast_to(p, (n, 3)),
                self._bmax,
                self._bmax,
                BLOCK_CELLS,
            )
        los = states == LOS
        gain = gains_or_none(self.bs_xyz, p, los, self._link_par)  # compiled, same bits
        if gain is None:  # outside what the kernel takes: the validating path names the problem
            gain = channel_gain_db(self.bs_xyz, np.broadcast_to(p, (n, 3)), los, self.scenario, self._aim)
        if self.scenario.radio.shadow_fading:
            self.last_shadow_db = draw_shadow_fading_db(np.full(n, p[2]), los, self._rng)
            gain = gain - self.last_shadow_db
        # The gains come from validated positions (channel_gain_db checks them and the path-loss
        # validity ranges), so the capacities use the unchecked forms of uplink_capacity_bps,
        # downlink_sinr_db and downlink_capacity_bps: same operations on the same (0-d array)
        # operand types, hence the same bits (tests/sim/test_mission_fast_paths.py compares them).
        g_s = np.asarray(gain[self.serving], dtype=np.float64)
        snr_db = unchecked_uplink_snr_db(g_s, self._ul_noise_dbm, self.scenario)
        ul = float(unchecked_shannon_capacity_bps(snr_db, self._ul_bandwidth_hz))
        sinr = float(
            unchecked_downlink_sinr_db(g_s, gain[self._interferers], self._dl_noise_mw, self.scenario)
        )
        dl = float(unchecked_shannon_capacity_bps(np.asarray(sinr, dtype=np.float64), self._dl_bandwidth_hz))
        return TrueLink(los, gain, ul, sinr, dl)


def pick_serving_bs(
    scenario: Scenario, city: City, start_m: NDArray[np.float64], destination_m: NDArray[np.float64]
) -> int:
    """The one serving BS for the whole mission, by ``mission.serving_bs`` (paper Sec. V-A).

    ``strongest_at_start``: the highest true channel gain at the start (what a UE's cell
    selection does; an aimed UAV antenna measures each candidate through its own beam, so at the
    same peak gain); ``nearest_to_start`` / ``nearest_to_midpoint``: horizontal distance.
    """
    rule = scenario.mission.serving_bs
    bs_xyz = np.stack([b.position_m for b in city.stations])
    p = np.asarray(start_m, dtype=np.float64).reshape(3)
    if rule == "nearest_to_start":
        return int(np.argmin(np.linalg.norm(bs_xyz[:, :2] - p[:2], axis=1)))
    if rule == "nearest_to_midpoint":
        mid = (p + np.asarray(destination_m, dtype=np.float64).reshape(3)) / 2
        return int(np.argmin(np.linalg.norm(bs_xyz[:, :2] - mid[:2], axis=1)))
    pts = np.broadcast_to(p, bs_xyz.shape).copy()
    los = true_los(city, bs_xyz, pts)
    return int(np.argmax(channel_gain_db(bs_xyz, pts, los, scenario)))
