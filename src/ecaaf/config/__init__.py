"""The Scenario: one typed, validated, TOML-backed configuration for a whole study.

Defaults reproduce the seed paper's case study (Chen et al., "Edge Computing Assisted
Autonomous Flight for UAV", Sec. V-A) and the standards it cites; every field's
``description`` names its unit and the source of its default. Sources that could not be
confirmed in a primary document are marked *(assumed)*; see ``shared/reference/parameters.md``.

Load with :func:`load_scenario`, dump with :func:`dump_scenario`; validation errors are
turned into one readable line by :func:`describe_validation_error`.
"""

from ecaaf.config._base import ITU_P1410_STATISTICS, Environment
from ecaaf.config.faults import FAULT_KINDS, FaultsConfig
from ecaaf.config.handover import HandoverConfig
from ecaaf.config.pipeline import OffloadConfig, VisionConfig
from ecaaf.config.planning import (
    CollisionModel,
    FieldConfig,
    MpcConfig,
    MpcSolver,
    PlanningConfig,
    PlusConfig,
    SafetyConfig,
    WarmStart,
)
from ecaaf.config.radio import CsiConfig, RadioConfig, RadioMapConfig
from ecaaf.config.scenario import (
    Scenario,
    describe_validation_error,
    dump_scenario,
    load_scenario,
    scenario_from_dict,
    scenario_to_toml,
)
from ecaaf.config.study import CampaignConfig, MissionConfig
from ecaaf.config.world import AreaConfig, CityConfig, StationsConfig, UavConfig

__all__ = [
    "FAULT_KINDS",
    "ITU_P1410_STATISTICS",
    "AreaConfig",
    "CampaignConfig",
    "CityConfig",
    "CollisionModel",
    "CsiConfig",
    "Environment",
    "FaultsConfig",
    "FieldConfig",
    "HandoverConfig",
    "MissionConfig",
    "MpcConfig",
    "MpcSolver",
    "OffloadConfig",
    "PlanningConfig",
    "PlusConfig",
    "RadioConfig",
    "RadioMapConfig",
    "SafetyConfig",
    "Scenario",
    "StationsConfig",
    "UavConfig",
    "VisionConfig",
    "WarmStart",
    "describe_validation_error",
    "dump_scenario",
    "load_scenario",
    "scenario_from_dict",
    "scenario_to_toml",
]
