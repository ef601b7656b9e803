"""Online LoS-aware trajectory planning (paper Sec. IV-C): one planner, three beliefs.

Public API (see ``docs/interfaces.md``): :class:`~ecaaf.planning.planner.OnlinePlanner`
(``replan(strategy, position_m, velocity_mps, t_s) -> Plan``), the strategies and their registry
in :mod:`ecaaf.planning.strategies`, the belief protocol in :mod:`ecaaf.planning.belief`.
Modules are imported on use: ``from ecaaf.planning.planner import OnlinePlanner``.
"""
