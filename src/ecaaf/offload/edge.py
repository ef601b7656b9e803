"""Where a frame's SLAM runs: the edge server (remote) or the onboard computer (local).

Paper Sec. III-B: the UAV offloads video to its serving BS, the edge server (ES) extracts map
features and the pose, and returns them on the downlink; Sec. V: onboard SLAM is the
fall-back, "simpler and has inferior map quality". Both sides share one protocol, frames in and
features out, so a networked ES (a process behind a socket) can replace the in-process one
without touching the mission loop. Transfer times and downlink losses are not simulated here
(that is :mod:`ecaaf.offload.model`); a processor only turns a frame into features.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from ecaaf.config import Scenario, VisionConfig
from ecaaf.vision.camera import DepthFrame
from ecaaf.vision.slam import SlamFeatures, SlamProcessor


@runtime_checkable
class EdgeServer(Protocol):
    """Anything that turns a depth frame into SLAM features (an ES, or the onboard SLAM)."""

    @property
    def mode(self) -> str: ...

    def process(self, frame: DepthFrame, pose_noise_m: float | None = None) -> SlamFeatures:
        """Features of ``frame``; ``pose_noise_m`` overrides the pose noise (1-sigma, m) for it."""
        ...


class InProcessEdgeServer:
    """The edge server's SLAM run in this process: full quality (all rays, full range, edge noise)."""

    def __init__(self, cfg: VisionConfig, rng: np.random.Generator) -> None:
        self._slam = SlamProcessor(cfg, "edge", rng)

    @property
    def mode(self) -> str:
        return "edge"

    def process(self, frame: DepthFrame, pose_noise_m: float | None = None) -> SlamFeatures:
        return self._slam.process(frame, pose_noise_m)


class OnboardSlam:
    """The UAV's own SLAM: decimated rays, shorter range, more pose noise (``VisionConfig.local_*``)."""

    def __init__(self, cfg: VisionConfig, rng: np.random.Generator) -> None:
        self._slam = SlamProcessor(cfg, "local", rng)

    @property
    def mode(self) -> str:
        return "local"

    def process(self, frame: DepthFrame, pose_noise_m: float | None = None) -> SlamFeatures:
        return self._slam.process(frame, pose_noise_m)


def default_processors(scenario: Scenario) -> tuple[InProcessEdgeServer, OnboardSlam]:
    """Edge and onboard SLAM with independent noise streams ``rng("vision", "edge"|"local")``."""
    return (
        InProcessEdgeServer(scenario.vision, scenario.rng("vision", "edge")),
        OnboardSlam(scenario.vision, scenario.rng("vision", "local")),
    )
