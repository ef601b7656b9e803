"""campaign.missions_per_city: several missions in one city, each from the previous one's map;
the default (1) is the paper's campaign, test for test."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ecaaf.config import Scenario, scenario_from_dict
from ecaaf.errors import ConfigError
from ecaaf.experiments.campaign import DEFAULT_RUNNER, config_hash, derive_test_scenario, run_campaign
from ecaaf.experiments.endpoints import mission_endpoints
from ecaaf.sim.metrics import compute_metrics
from ecaaf.sim.mission import Mission
from ecaaf.world import build_city


def _scenario(n: int, tests: int = 4, **extra: object) -> Scenario:
    return scenario_from_dict({"seed": 5, "campaign": {"tests": tests, "missions_per_city": n}, **extra})


@pytest.mark.parametrize("bad", [0, 21, 1.5])
def test_missions_per_city_is_validated_naming_the_field(bad: object) -> None:
    with pytest.raises(ConfigError, match=r"campaign\.missions_per_city: .*"):
        _scenario(bad)  # type: ignore[arg-type]


def test_missions_of_a_city_share_its_seed_and_draw_their_own_endpoints() -> None:
    one, two = _scenario(1), _scenario(2)
    t = [derive_test_scenario(two, i) for i in range(4)]
    assert t[0].seed == t[1].seed != t[2].seed == t[3].seed
    assert t[0].mission.start_m != t[1].mission.start_m
    # mission 0 of city c is test c of the paper's campaign (same city, same endpoints)
    for c in range(2):
        paper = derive_test_scenario(one, c)
        assert (t[2 * c].seed, t[2 * c].mission.start_m, t[2 * c].mission.destination_m) == (
            paper.seed,
            paper.mission.start_m,
            paper.mission.destination_m,
        )
    assert config_hash(one, DEFAULT_RUNNER) != config_hash(two, DEFAULT_RUNNER)


def test_a_city_s_second_mission_flies_from_the_first_one_s_map(tmp_path: Path) -> None:
    sc = _scenario(
        2,
        tests=2,
        area={"size_x_m": 200.0, "size_y_m": 200.0},
        mission={"strategies": ["ecaaf"], "time_limit_s": 90.0},
        campaign={"tests": 2, "missions_per_city": 2, "distance_min_m": 80.0, "distance_max_m": 110.0},
    )
    run_campaign(sc, tmp_path / "c", workers=1, progress=False)
    recs = [json.loads(p.read_text()) for p in sorted((tmp_path / "c" / "tests").glob("*.json"))]
    assert [(r["city"], r["mission"]) for r in recs] == [(0, 0), (0, 1)]
    assert recs[0]["seed"] == recs[1]["seed"] and recs[0]["start_m"] != recs[1]["start_m"]
    for r in recs:
        assert r["safety"]["ecaaf"]["collisions"] == 0 and r["metrics"]["ecaaf"]["distance_m"] > 0
    # the record of mission 1 is that of a mission from mission 0's map, not from nothing

    t0, t1 = derive_test_scenario(sc, 0), derive_test_scenario(sc, 1)
    city = build_city(t1)
    first = Mission(t0, city, *mission_endpoints(t0, city), "ecaaf")
    first.run()

    fresh = compute_metrics(Mission(t1, city, *mission_endpoints(t1, city), "ecaaf").run(), city)
    reused = compute_metrics(
        Mission(t1, city, *mission_endpoints(t1, city), "ecaaf", first.map_state()).run(), city
    )
    assert np.isclose(recs[1]["metrics"]["ecaaf"]["duration_s"], reused.duration_s)
    assert reused.duration_s != fresh.duration_s
