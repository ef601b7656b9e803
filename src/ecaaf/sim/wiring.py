"""Wiring the real models into the strategies' beliefs (paper Sec. V-A).

What each strategy is given — and only that:

- **baseline**: its own explored map (obstacles), the Al-Hourani probabilistic LoS model of the
  configured environment and the free-space + excess-loss capacities it implies;
- **ecaaf**: its own explored map and a radio map built from it (serving BS), corrected by the
  serving BS's CSI reports;
- **globemap**: the true city as a fully known map and a radio map of it for *all* BSs (so it
  can predict the downlink interference of the non-serving ones);
- **ecaaf-plus** (and its ablations, :data:`ecaaf.planning.explorer.PLUS_STRATEGIES`): its own
  explored map, a probabilistic radio map of the serving BS built from it and the city's stated
  statistics (:meth:`~ecaaf.mapping.plosmap.CityPrior.from_scenario`), on the time-to-go field's
  horizontal step and the radio map's altitude layers, and the scenario's settings.

Every strategy's speed model is the offloading model's (capacity -> map-update rate -> speed,
:func:`ecaaf.offload.model.predicted_speed_limit_mps`); strategies that do not know the other
BSs cannot predict downlink losses and pass no SINR.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from ecaaf.comm.antenna import bs_gain_dbi, uav_gain_dbi
from ecaaf.comm.link import downlink_sinr_db, uplink_capacity_bps
from ecaaf.comm.pathloss import al_hourani_excess_db, al_hourani_los_probability, fspl_db
from ecaaf.config import Scenario
from ecaaf.errors import InputError
from ecaaf.geometry.los import LOS, NLOS
from ecaaf.mapping.explored import ExploredMap
from ecaaf.mapping.plosmap import CityPrior, ProbabilisticRadioMap
from ecaaf.mapping.radiomap import (
    CsiCorrection,
    LinkTableBank,
    RadioMap,
    RadioQuery,
    comm_link_model,
    grid_axis,
)
from ecaaf.offload.model import OffloadModel, predicted_speed_limit_mps
from ecaaf.planning.explorer import PLUS_STRATEGIES
from ecaaf.planning.strategies import Strategy, StrategyInputs
from ecaaf.world.city import City

FloatArray = NDArray[np.float64]


def _al_hourani_capacity(
    scenario: Scenario,
) -> Callable[[FloatArray, FloatArray, FloatArray], FloatArray]:
    """(bs_xyz, uav_xyz, los) -> uplink bit/s with PL = FSPL + eta_LoS/NLoS (Al-Hourani 2014), to
    ``bs_xyz`` as the serving BS (an aimed UAV antenna points at it: its peak gain)."""
    eta_los, eta_nlos = al_hourani_excess_db(scenario.city.environment)

    def capacity(bs_xyz: FloatArray, uav_xyz: FloatArray, los: FloatArray) -> FloatArray:
        d3d = np.maximum(np.linalg.norm(uav_xyz - bs_xyz, axis=-1), 1.0)
        gain = (
            bs_gain_dbi(bs_xyz, uav_xyz, scenario.radio)
            + uav_gain_dbi(uav_xyz, bs_xyz, scenario.uav)
            - fspl_db(d3d, scenario.radio.carrier_ghz)
            - np.where(np.asarray(los, dtype=bool), eta_los, eta_nlos)
        )
        return np.asarray(uplink_capacity_bps(gain, scenario))

    return capacity


class PlanningRadioMap:
    """The radio map as the planner sees it: fast table queries, clamped into the grid volume.

    The planner samples tens of thousands of points per replanning step, some a little beyond
    the area or the altitude layers (warm starts, rollouts); there it gets the belief at the
    nearest edge, while the radio map itself keeps rejecting out-of-map queries as bad input.

    The last query is memoised until the map changes through :meth:`update` or
    :meth:`apply_csi`: the time-to-go field asks for the speed and the NLoS of the same 50 k
    cell centres one after the other (two radio-map queries of its periodic refresh, one now).
    """

    def __init__(self, radio_map: RadioMap) -> None:
        self.radio_map = radio_map
        rm = radio_map
        self._lo = np.array([rm.x_m[0], rm.y_m[0], rm.z_m[0]])
        self._hi = np.array([rm.x_m[-1], rm.y_m[-1], rm.z_m[-1]])
        self._last: tuple[int, FloatArray, RadioQuery] | None = None

    def query(self, b: int, xyz: FloatArray) -> RadioQuery:
        p = np.asarray(xyz, dtype=np.float64)
        last = self._last
        if last is not None and last[0] == b and last[1].shape == p.shape and np.array_equal(last[1], p):
            return last[2]
        if not np.all(np.isfinite(p)):
            raise InputError("radio-map query contains NaN or infinity")
        q = self.radio_map.query_table(b, np.clip(p, self._lo, self._hi))
        for a in (q.state, q.gain_db, q.capacity_bps):
            a.flags.writeable = False  # shared with the next identical query
        self._last = (b, p.copy(), q)
        return q

    @property
    def tables_version(self) -> int:
        """The radio map's :attr:`~ecaaf.mapping.radiomap.RadioMap.tables_version`: what
        :meth:`query` answers changes only with it."""
        return self.radio_map.tables_version

    def update(
        self, explored: ExploredMap, changed_ix: NDArray[np.intp], changed_iy: NDArray[np.intp]
    ) -> int:
        n = self.radio_map.update(explored, changed_ix, changed_iy)
        if n:
            self._last = None
        return n

    def apply_csi(self, b: int, uav_xyz: FloatArray, inferred_los: NDArray[np.bool_]) -> CsiCorrection:
        p = np.clip(np.asarray(uav_xyz, dtype=np.float64), self._lo, self._hi)
        self._last = None
        return self.radio_map.apply_csi(b, p, inferred_los)


def strategy_inputs(
    name: str,
    scenario: Scenario,
    city: City,
    serving_bs: int,
    explored: ExploredMap,
    offload: OffloadModel,
    link_tables: LinkTableBank | None = None,
) -> StrategyInputs:
    """The inputs of strategy ``name``; radio maps are built only for strategies that use them.

    The radio maps' channel aims an ``aimed`` UAV antenna at the serving BS (fixed for the
    mission), so every BS's table -- the interferers' too -- holds the gain through that pattern.
    ``link_tables``: a bank the radio maps take their gain and bin tables from where it can give
    them (the same bits; :mod:`ecaaf.mapping.radiomap.bank`), None: computed here."""
    bs_xyz = np.stack([b.position_m for b in city.stations])
    link = comm_link_model(scenario, aim_xyz=bs_xyz[serving_bs])
    builtin = name in ("baseline", "ecaaf", "globemap", *PLUS_STRATEGIES)
    handover = scenario.handover.mode == "a3"
    if handover and name in PLUS_STRATEGIES:
        raise InputError(f"strategy {name!r} does not follow a handover yet: use [handover] mode = 'fixed'")
    true_map = (
        ExploredMap.from_truth(city.heights_m, city.cell_m) if name == "globemap" or not builtin else None
    )
    return StrategyInputs(
        speed_model=lambda up, sinr, downlink_los=None: predicted_speed_limit_mps(
            offload, up, downlink_sinr_db=sinr, downlink_los=downlink_los
        ),
        serving_bs=serving_bs,
        bs_positions_m=bs_xyz,
        explored=explored,
        true_map=true_map,
        los_probability=lambda el: al_hourani_los_probability(el, scenario.city.environment),
        uplink_capacity_bps=_al_hourani_capacity(scenario),
        # ECAAF asks about its serving BS only (speed, NLoS, CSI, the trace's predicted state):
        # the other BSs' tables would be built and updated for nothing (~2/3 of its map work).
        # With handover, every BS's table, each through a beam aimed at its own BS (what the UAV
        # gets once served by it): the radio maps of all the BSs it may hear.
        explored_radio_map=(
            PlanningRadioMap(
                RadioMap.build(
                    explored, city.stations, scenario, link=comm_link_model(scenario), bank=link_tables
                )
            )
            if handover
            else PlanningRadioMap(
                RadioMap.build(
                    explored,
                    city.stations,
                    scenario,
                    link=link,
                    active=[serving_bs] if builtin else None,
                    bank=link_tables,
                )
            )
        )
        if name == "ecaaf" or not builtin
        else None,
        true_radio_map=PlanningRadioMap(
            RadioMap.build(true_map, city.stations, scenario, link=link, bank=link_tables)
        )
        if true_map is not None and not handover
        else None,
        handover=handover,
        # GlobeMap with handover: one true-map radio map per serving BS, the beam aimed at it
        # (the interferers seen off that beam, as the true channel sees them).
        true_radio_maps=tuple(
            PlanningRadioMap(
                RadioMap.build(
                    true_map,
                    city.stations,
                    scenario,
                    link=comm_link_model(scenario, aim_xyz=xyz),
                    bank=link_tables,
                )
            )
            for xyz in bs_xyz
        )
        if true_map is not None and handover
        else None,
        downlink_sinr_db=lambda g_serving, g_int: downlink_sinr_db(g_serving, g_int, scenario),
        probabilistic_radio_map=probabilistic_radio_map(scenario, city, serving_bs, explored, offload)
        if name in PLUS_STRATEGIES or not builtin
        else None,
        scenario=scenario,
    )


def probabilistic_radio_map(
    scenario: Scenario, city: City, serving_bs: int, explored: ExploredMap, offload: OffloadModel
) -> ProbabilisticRadioMap:
    """The ``ecaaf-plus`` link belief: P(LoS) of the serving BS over ``explored`` and the city's
    stated statistics, with the offloading model's speed limits per state.

    Its horizontal step is the time-to-go field's (the field reads it at every cell, so a finer
    grid would be computed for nothing; the MPC's stage probes interpolate), its altitude layers
    the radio map's; the channel aims an ``aimed`` UAV antenna at the serving BS.
    """
    area, rc = scenario.area, scenario.radiomap
    step = scenario.planning.field.xy_step_m
    bs_xyz = np.stack([b.position_m for b in city.stations])
    return ProbabilisticRadioMap(
        explored,
        bs_xyz,
        grid_axis(0.0, area.size_x_m, step),
        grid_axis(0.0, area.size_y_m, step),
        grid_axis(rc.z_min_m, rc.z_max_m, rc.z_step_m),
        CityPrior.from_scenario(scenario, city.stations),
        comm_link_model(scenario, aim_xyz=bs_xyz[serving_bs]),
        speed_model=lambda c: predicted_speed_limit_mps(offload, c),
        # the interferers' rays too when their downlink interference is predicted
        active=None if scenario.planning.plus.predict_interference else [serving_bs],
    )


def predicted_state(strategy: Strategy, serving_bs: int, xyz_m: FloatArray) -> int:
    """The strategy's predicted state of the link to the serving BS at the UAV (radio-map state
    where it has one)."""
    radio_map = getattr(strategy, "radio_map", None)
    if isinstance(radio_map, PlanningRadioMap):
        p = np.clip(np.asarray(xyz_m, dtype=float).reshape(1, 3), radio_map._lo, radio_map._hi)
        # the state of RadioMap.query (its exact per-point state) without the gain and
        # capacity interpolations that query adds and the trace does not record
        return int(radio_map.radio_map.exact_state(serving_bs, p)[0])
    # with handover the planner's NLoS is the best BS's; the trace's is the serving BS's
    serving_nlos = getattr(strategy, "serving_nlos", strategy.predicted_nlos)
    nlos = float(np.asarray(serving_nlos(np.asarray(xyz_m, dtype=float).reshape(1, 3))).ravel()[0])
    return NLOS if nlos >= 0.5 else LOS
