"""Online LoS-aware trajectory planning (paper Sec. IV-C): one planner, three beliefs.

Public API (see ``docs/interfaces.md``): :class:`OnlinePlanner`
(``replan(strategy, position_m, velocity_mps, t_s) -> Plan``), the strategies and their registry
(:func:`register_strategy`, :func:`make_strategy`, :mod:`ecaaf.planning.strategies`), the belief
protocol (:mod:`ecaaf.planning.belief`).

Inside: :mod:`.planner` (one replanning step, composing the pieces below), :mod:`.field_cache`
(the step's belief, obstacles and time-to-go field, reused between steps), :mod:`.warmstart`
(the MPC's warm start and stage data), :mod:`.context` (what one step knows),
:mod:`.trajectory` (plans, exact simulation, braking), :mod:`.raster` (the inflated obstacle
raster: the definition of safety), and the sub-packages :mod:`.field` (the time-to-go field),
:mod:`.mpc` (the MPC) and :mod:`.safety` (building boxes and the safety gate).
"""

from ecaaf.planning import explorer as _explorer  # noqa: F401  (registers the ecaaf-plus strategies)
from ecaaf.planning.planner import OnlinePlanner
from ecaaf.planning.strategies import Strategy, StrategyInputs, make_strategy, register_strategy
from ecaaf.planning.trajectory import Plan

__all__ = ["OnlinePlanner", "Plan", "Strategy", "StrategyInputs", "make_strategy", "register_strategy"]
