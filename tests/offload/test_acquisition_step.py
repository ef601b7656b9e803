"""The wired acquisition step: mode choice, lost messages leave the map untouched, speed limit."""

from __future__ import annotations

import numpy as np
import pytest

from ecaaf.config import Scenario
from ecaaf.mapping.explored import QUALITY_EDGE, QUALITY_LOCAL, ExploredMap
from ecaaf.offload.acquire import MapAcquisition
from ecaaf.world.city import generate_manhattan


@pytest.fixture(scope="module")
def setup():  # type: ignore[no-untyped-def]
    s = Scenario.model_validate({"vision": {"width_px": 40, "height_px": 20}})
    city = generate_manhattan(s)
    street = np.argwhere(city.heights_m == 0)[3000]
    return s, city, np.array([street[0] + 0.5, street[1] + 0.5, 30.0])


def test_good_link_offloads_and_fuses(setup) -> None:  # type: ignore[no-untyped-def]
    s, city, pos = setup
    em = ExploredMap.empty(city.shape, city.cell_m, 150.0)
    acq = MapAcquisition(s, em)
    st = acq.step(city, pos, np.array([1.0, 0.0, 0.0]), 16e6, 50e6, 10.0)
    assert st.decision.mode == "edge" and st.delivered
    assert st.features.quality == QUALITY_EDGE
    assert st.decision.update_rate_hz == pytest.approx(16.0)  # first message: no downlink size yet
    assert st.decision.speed_limit_mps == pytest.approx(8.0)
    assert st.changed[0].size > 0 and em.known.sum() > 0
    assert acq.last_feature_bits == st.features.size_bits
    nxt = acq.decide(16e6, 50e6, 10.0)  # now the previous message's download counts
    assert nxt.update_rate_hz == pytest.approx(1 / (1e6 / 16e6 + st.features.size_bits / 50e6))


def test_lost_message_leaves_the_map_untouched(setup) -> None:  # type: ignore[no-untyped-def]
    s, city, pos = setup
    em = ExploredMap.empty(city.shape, city.cell_m, 150.0)
    acq = MapAcquisition(s, em)
    # a scalar SINR below the threshold: every message is lost -> edge rate 0 -> local wins
    st = acq.step(city, pos, np.array([1.0, 0.0, 0.0]), 16e6, 50e6, -20.0)
    assert st.decision.mode == "local" and st.features.quality == QUALITY_LOCAL
    assert st.decision.speed_limit_mps == pytest.approx(s.offload.local_frame_rate_hz / 2)
    assert em.known.sum() > 0


def test_weak_uplink_goes_local(setup) -> None:  # type: ignore[no-untyped-def]
    s, city, pos = setup
    em = ExploredMap.empty(city.shape, city.cell_m, 150.0)
    st = MapAcquisition(s, em).step(city, pos, None, 3e6, 50e6, 10.0, yaw_rad=0.0)
    assert st.decision.mode == "local" and st.delivered
    assert st.decision.update_rate_hz == pytest.approx(6.0)


def test_edge_chosen_but_message_lost(setup) -> None:  # type: ignore[no-untyped-def]
    s, city, pos = setup
    em = ExploredMap.empty(city.shape, city.cell_m, 150.0)
    acq = MapAcquisition(s, em)
    # one in three messages expected lost: 16 x 2/3 = 10.7 updates/s > 6 onboard -> edge
    st = acq.step(
        city, pos, np.array([0.0, 1.0, 0.0]), 16e6, 50e6, -20.0, expected_sinr_db=[10.0, 10.0, -20.0]
    )
    assert st.decision.mode == "edge"
    assert st.decision.update_rate_hz == pytest.approx(16.0 * 2 / 3)
    assert not st.delivered and st.changed[0].size == 0
    assert not em.observed.any()
