"""ecaaf: Edge Computing Assisted Autonomous Flight for cellular-connected UAVs.

Stages, in the order of one mission step (paper Fig. 4): ``world`` (the true city and base
stations) → ``comm`` (path loss, antennas, link budget, CSI) → ``vision`` and ``offload``
(camera frames, edge/onboard SLAM, map-update rate and speed limit) → ``mapping`` (explored map,
radio map; on ``geometry``, the LoS engine) → ``planning`` (time-to-go field, MPC, strategies) →
``sim`` (the closed loop) → ``experiments`` (case study, campaign, report), with ``plots`` and
``cli`` on top. The import order (what may import what) is checked by ``tests/test_layering.py``.

The names a user starts from are exported here and imported on first use, so ``import ecaaf``
stays cheap::

    import ecaaf

    scenario = ecaaf.load_scenario(seed=0, mission={"time_limit_s": 30.0})
    city = ecaaf.build_city(scenario)
    start, goal = ecaaf.mission_endpoints(scenario, city)
    result = ecaaf.run_mission(scenario, city, start, goal, "ecaaf")
    print(ecaaf.compute_metrics(result, city))

    cs = ecaaf.run_case_study(out_dir="out/case-study")  # the paper's case study, all strategies
    print(cs.table())
"""

import logging
import os
from importlib import import_module
from importlib.metadata import PackageNotFoundError, version
from typing import TYPE_CHECKING, Any

# numba's OpenMP thread pool spin-waits between parallel regions; the mission loop launches
# thousands of small kernels, and with spinning each launch costs ~8 ms on a loaded 2-core
# machine instead of ~50 us. Passive waiting is set before numba loads libgomp (a user's own
# setting wins).
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

# A library logs but never configures output: silent unless the application (or the CLI) asks.
logging.getLogger("ecaaf").addHandler(logging.NullHandler())

try:
    __version__ = version("ecaaf")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+src"

if TYPE_CHECKING:
    from ecaaf.config import Scenario, load_scenario
    from ecaaf.experiments.campaign import CampaignOutcome, run_campaign
    from ecaaf.experiments.case_study import CaseStudy, run_case_study
    from ecaaf.experiments.endpoints import mission_endpoints
    from ecaaf.planning.strategies import register_strategy
    from ecaaf.sim.metrics import MissionMetrics, compute_metrics
    from ecaaf.sim.mission import Mission, run_mission
    from ecaaf.sim.trace import MissionResult
    from ecaaf.world import City, build_city

#: The Gymnasium id of :mod:`ecaaf.env`'s environment, registered on import when gymnasium is
#: installed (the ``[gym]`` extra); its entry point is imported only by ``gymnasium.make``.
GYM_ENV_ID = "ecaaf/CityFlight-v0"


def _register_gym_env() -> None:
    from importlib.util import find_spec

    if find_spec("gymnasium") is None:
        return
    from gymnasium.envs.registration import register, registry

    if GYM_ENV_ID not in registry:
        register(id=GYM_ENV_ID, entry_point="ecaaf.env.city_flight:CityFlightEnv")


_register_gym_env()

#: Exported name -> the module that defines it (imported on first access, PEP 562).
_EXPORTS: dict[str, str] = {
    "Scenario": "ecaaf.config",
    "load_scenario": "ecaaf.config",
    "City": "ecaaf.world",
    "build_city": "ecaaf.world",
    "Mission": "ecaaf.sim.mission",
    "run_mission": "ecaaf.sim.mission",
    "MissionResult": "ecaaf.sim.trace",
    "mission_endpoints": "ecaaf.experiments.endpoints",
    "MissionMetrics": "ecaaf.sim.metrics",
    "compute_metrics": "ecaaf.sim.metrics",
    "CaseStudy": "ecaaf.experiments.case_study",
    "run_case_study": "ecaaf.experiments.case_study",
    "CampaignOutcome": "ecaaf.experiments.campaign",
    "run_campaign": "ecaaf.experiments.campaign",
    "register_strategy": "ecaaf.planning.strategies",
}


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'ecaaf' has no attribute {name!r}")
    value = getattr(import_module(module), name)
    globals()[name] = value  # later accesses skip this function
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS})


__all__ = [
    "GYM_ENV_ID",
    "CampaignOutcome",
    "CaseStudy",
    "City",
    "Mission",
    "MissionMetrics",
    "MissionResult",
    "Scenario",
    "__version__",
    "build_city",
    "compute_metrics",
    "load_scenario",
    "mission_endpoints",
    "register_strategy",
    "run_campaign",
    "run_case_study",
    "run_mission",
]
