"""The aimed UAV antenna used consistently where the mission computes the UAV gain: the true
channel (compiled and numpy), GlobeMap's true radio map, ECAAF's radio map, the Baseline's
expected capacity; and short closed-loop missions of every strategy with it."""

from __future__ import annotations

import numpy as np
import pytest

from ecaaf.comm.antenna import aimed_peak_gain_dbi, bs_gain_dbi, uav_gain_dbi
from ecaaf.comm.link import channel_gain_db, downlink_sinr_db, uplink_capacity_bps
from ecaaf.comm.pathloss import al_hourani_excess_db, fspl_db
from ecaaf.config import Scenario, scenario_from_dict
from ecaaf.experiments.endpoints import mission_endpoints
from ecaaf.mapping.explored import ExploredMap
from ecaaf.offload.model import OffloadModel, predicted_speed_limit_mps
from ecaaf.planning.strategies import make_strategy
from ecaaf.sim.mission import Mission
from ecaaf.sim.truth import TrueChannel
from ecaaf.sim.wiring import strategy_inputs
from ecaaf.world import build_city


def _scenario(**over: object) -> Scenario:
    return scenario_from_dict(
        {
            "seed": 2,
            "area": {"size_x_m": 200.0, "size_y_m": 200.0},
            "uav": {"antenna": "aimed"},
            "mission": {"start_dest_distance_m": 110.0, "time_limit_s": 4.0},
            **over,
        }
    )


@pytest.fixture(scope="module")
def world() -> tuple[Scenario, object]:
    s = _scenario()
    return s, build_city(s)


@pytest.mark.parametrize("serving", [0, 2])
def test_true_channel_aims_at_its_serving_bs(world, serving: int) -> None:
    s, city = world
    ch = TrueChannel(s, city, serving)
    rng = np.random.default_rng(1)
    pts = np.column_stack([rng.uniform(0, 200, 60), rng.uniform(0, 200, 60), rng.uniform(10, 50, 60)])
    pts = pts[city.is_free(pts)]
    peak = aimed_peak_gain_dbi(s.uav.aimed_beamwidth_deg)
    for p in pts:
        link = ch.link(p)  # the compiled gains
        want = channel_gain_db(
            ch.bs_xyz, np.broadcast_to(p, ch.bs_xyz.shape), link.los, s, ch.bs_xyz[serving]
        )
        np.testing.assert_array_equal(link.gain_db, want)
        # serving BS at the peak; each interferer through the serving beam, never above its own peak
        iso = channel_gain_db(ch.bs_xyz, np.broadcast_to(p, ch.bs_xyz.shape), link.los,
                              _scenario(uav={"antenna": "isotropic"}))  # fmt: skip
        assert link.gain_db[serving] == pytest.approx(iso[serving] + peak, abs=1e-9)
        others = [b for b in range(len(ch.bs_xyz)) if b != serving]
        g_int = uav_gain_dbi(p, ch.bs_xyz[others], s.uav, ch.bs_xyz[serving])
        np.testing.assert_allclose(link.gain_db[others], iso[others] + g_int, atol=1e-9)
        assert np.all(g_int <= peak)
        assert link.downlink_sinr_db == pytest.approx(
            float(downlink_sinr_db(link.gain_db[serving], link.gain_db[others], s)), abs=1e-9
        )


def test_beliefs_use_the_serving_beam(world) -> None:
    s, city = world
    serving = 1
    bs = np.stack([b.position_m for b in city.stations])
    explored = ExploredMap.empty(city.shape, city.cell_m, prior_max_m=s.city.height_max_m)
    offload = OffloadModel(s.vision, s.offload, s.uav, radio=s.radio)
    # GlobeMap: every BS's table through the serving BS's beam (its SINR prediction)
    glob = strategy_inputs("globemap", s, city, serving, explored, offload)
    rm = glob.true_radio_map.radio_map
    pts = np.stack(np.meshgrid(rm.x_m[::7], rm.y_m[::7], rm.z_m, indexing="ij"), axis=-1)
    for b in range(len(bs)):
        want = channel_gain_db(bs[b], pts, np.full(pts.shape[:-1], True), s, bs[serving]).astype(np.float32)
        np.testing.assert_array_equal(rm.gain_los_db[b][::7, ::7], want)
    # ECAAF: its serving BS's table at the peak gain
    ecaaf = strategy_inputs("ecaaf", s, city, serving, explored, offload).explored_radio_map.radio_map
    want = channel_gain_db(bs[serving], pts, np.full(pts.shape[:-1], False), s, bs[serving]).astype(
        np.float32
    )
    np.testing.assert_array_equal(ecaaf.gain_nlos_db[serving][::7, ::7], want)
    # Baseline: Al-Hourani capacities with the peak gain toward the serving BS
    base = strategy_inputs("baseline", s, city, serving, explored, offload)
    p = pts.reshape(-1, 3)
    flag = np.arange(len(p)) % 2 == 0
    eta_los, eta_nlos = al_hourani_excess_db(s.city.environment)
    d3d = np.maximum(np.linalg.norm(p - bs[serving], axis=-1), 1.0)
    g = (
        bs_gain_dbi(bs[serving], p, s.radio)
        + aimed_peak_gain_dbi(s.uav.aimed_beamwidth_deg)
        - fspl_db(d3d, s.radio.carrier_ghz)
        - np.where(flag, eta_los, eta_nlos)
    )
    np.testing.assert_allclose(
        base.uplink_capacity_bps(bs[serving], p, flag), uplink_capacity_bps(g, s), rtol=1e-12
    )


def test_globemap_predicts_delivery_with_the_link_state_it_knows(world) -> None:
    """Fading delivery: GlobeMap knows each point's true link state, so its predicted speed uses
    the Rician fading of LoS points and Rayleigh only where the link is NLoS."""
    s, city = world
    assert s.offload.downlink_model == "fading"
    serving = 1
    explored = ExploredMap.empty(city.shape, city.cell_m, prior_max_m=s.city.height_max_m)
    offload = OffloadModel(s.vision, s.offload, s.uav, radio=s.radio)
    inputs = strategy_inputs("globemap", s, city, serving, explored, offload)
    glob = make_strategy("globemap", inputs)
    rng = np.random.default_rng(3)
    pts = np.column_stack([rng.uniform(0, 200, 400), rng.uniform(0, 200, 400), rng.uniform(10, 50, 400)])
    pts = pts[city.is_free(pts)]
    q = inputs.true_radio_map.query(serving, pts)
    los = np.asarray(q.state) != 2
    assert 0 < los.sum() < len(los)  # both states among the points
    sinr = glob.downlink_sinr_at(pts)
    want = predicted_speed_limit_mps(
        offload, np.asarray(q.capacity_bps), downlink_sinr_db=sinr, downlink_los=los
    )
    got = glob.predicted_speed_limit_mps(pts)
    np.testing.assert_array_equal(got, want)
    rayleigh = predicted_speed_limit_mps(offload, np.asarray(q.capacity_bps), downlink_sinr_db=sinr)
    np.testing.assert_array_equal(got[~los], rayleigh[~los])
    assert np.all(got[los] >= rayleigh[los] - 1e-12) and np.any(got[los] > rayleigh[los])


@pytest.mark.parametrize("strategy", ["baseline", "ecaaf", "globemap"])
def test_a_few_seconds_of_a_mission_with_the_aimed_antenna(strategy: str) -> None:
    s = _scenario(radio={"non_serving_cell_load": 0.5})
    city = build_city(s)
    start, goal = mission_endpoints(s, city)
    m = Mission(s, city, start, goal, strategy)
    result = m.run()
    tr = result.trace
    assert result.end_reason in ("time_limit", "arrived"), result.end_reason
    assert len(tr["t_s"]) >= 20 and np.all(np.isfinite(tr["uplink_bps"]))
    assert np.all(np.isfinite(tr["downlink_sinr_db"]))
