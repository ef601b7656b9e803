"""Edge-server protocol: in-process ES and onboard SLAM are interchangeable processors."""

from __future__ import annotations

import numpy as np

from ecaaf.config import Scenario
from ecaaf.mapping.explored import QUALITY_EDGE, QUALITY_LOCAL
from ecaaf.offload.edge import EdgeServer, InProcessEdgeServer, OnboardSlam, default_processors
from ecaaf.vision.camera import DepthCamera
from ecaaf.world.city import generate_manhattan


def _frame(s: Scenario):  # type: ignore[no-untyped-def]
    city = generate_manhattan(s)
    street = np.argwhere(city.heights_m == 0)[4000]
    pos = np.array([street[0] + 0.4, street[1] + 0.3, 30.0])
    return DepthCamera(s.vision).render(city, pos, 0.8)


def test_both_processors_satisfy_the_protocol() -> None:
    s = Scenario.model_validate({"vision": {"width_px": 40, "height_px": 20}})
    edge, onboard = default_processors(s)
    assert isinstance(edge, EdgeServer) and isinstance(onboard, EdgeServer)
    assert isinstance(edge, InProcessEdgeServer) and isinstance(onboard, OnboardSlam)
    f = _frame(s)
    fe, fl = edge.process(f), onboard.process(f)
    assert (edge.mode, fe.quality, fe.source) == ("edge", QUALITY_EDGE, "edge")
    assert (onboard.mode, fl.quality, fl.source) == ("local", QUALITY_LOCAL, "local")
    assert fl.size_bits < fe.size_bits < s.vision.frame_bits  # features are much less data


def test_noise_streams_are_reproducible_and_independent() -> None:
    s = Scenario.model_validate({"seed": 5, "vision": {"width_px": 20, "height_px": 10, "pose_noise_m": 0.4}})
    f = _frame(s)
    a_edge, a_local = default_processors(s)
    b_edge, _ = default_processors(s)
    pa, pb = a_edge.process(f).pose_m, b_edge.process(f).pose_m
    np.testing.assert_array_equal(pa, pb)
    assert not np.array_equal(pa, a_local.process(f).pose_m)
    assert not np.array_equal(pa, f.position_m)
