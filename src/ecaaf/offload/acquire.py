"""One map-acquisition step of the mission loop: capture, choose the mode, process, deliver, fuse.

Paper Fig. 4 / Sec. III-B: the UAV captures a frame, offloads it to the edge (or processes it
onboard when that gives the higher map-update rate, Sec. V), receives the features on the
downlink (lost when the downlink SINR is below the threshold) and merges them into its
explored map; the chosen mode's update rate sets the speed limit (Sec. IV-B).

The feature-message size that enters the decision is the size of the *previous* edge message
(the next one is not known before the frame is processed); before the first one it is 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ecaaf.config import Scenario
from ecaaf.mapping.explored import Cells, ExploredMap
from ecaaf.offload.edge import EdgeServer, default_processors
from ecaaf.offload.model import ModeDecision, OffloadModel, downlink_delivered
from ecaaf.vision.camera import DepthCamera, DepthFrame
from ecaaf.vision.slam import SlamFeatures
from ecaaf.world.city import City

_EMPTY: Cells = (np.empty(0, dtype=np.intp), np.empty(0, dtype=np.intp))


@dataclass(frozen=True, eq=False)
class AcquisitionStep:
    decision: ModeDecision  # mode, update rate, speed limit
    frame: DepthFrame
    features: SlamFeatures
    delivered: bool  # False: the edge's feature message was lost on the downlink
    changed: Cells  # cells whose interval changed in the explored map


class MapAcquisition:
    """Camera + edge/onboard SLAM + offloading model + explored map, wired as in the paper."""

    def __init__(
        self,
        scenario: Scenario,
        explored: ExploredMap,
        *,
        edge: EdgeServer | None = None,
        onboard: EdgeServer | None = None,
        pipelined: bool = False,
    ) -> None:
        default_edge, default_onboard = default_processors(scenario)
        self.camera = DepthCamera(scenario.vision)
        self.edge: EdgeServer = edge if edge is not None else default_edge
        self.onboard: EdgeServer = onboard if onboard is not None else default_onboard
        self.model = OffloadModel(scenario.vision, scenario.offload, scenario.uav, pipelined=pipelined)
        self.threshold_db = scenario.offload.downlink_sinr_threshold_db
        self.explored = explored
        self.last_feature_bits = 0

    def step(
        self,
        city: City,
        position_m: NDArray[np.float64],
        velocity_mps: NDArray[np.float64] | None,
        uplink_bps: float,
        downlink_bps: float,
        downlink_sinr_db: float,
        *,
        yaw_rad: float | None = None,
        expected_sinr_db: ArrayLike | None = None,
    ) -> AcquisitionStep:
        """Process one frame; the map is updated only if its features arrive.

        ``downlink_sinr_db`` is the SINR this frame's feature message meets; the mode decision
        uses ``expected_sinr_db`` (e.g. SINR samples over the step, giving a loss probability)
        when given, else the same value.
        """
        frame = self.camera.render(city, position_m, yaw_rad, velocity_mps=velocity_mps)
        expect = downlink_sinr_db if expected_sinr_db is None else expected_sinr_db
        decision = self.model.decide(uplink_bps, downlink_bps, expect, self.last_feature_bits)
        if decision.mode == "edge":
            features = self.edge.process(frame)
            self.last_feature_bits = features.size_bits
            delivered = bool(downlink_delivered(downlink_sinr_db, self.threshold_db))
        else:
            features = self.onboard.process(frame)
            delivered = True  # onboard results do not travel on the link
        changed = self.explored.merge(features) if delivered else _EMPTY
        return AcquisitionStep(decision, frame, features, delivered, changed)

    def decide(self, uplink_bps: float, downlink_bps: float, downlink_sinr_db: ArrayLike) -> ModeDecision:
        """The decision alone (for planning ahead with predicted capacities)."""
        return self.model.decide(uplink_bps, downlink_bps, downlink_sinr_db, self.last_feature_bits)
