"""Three strategies, one planner, three beliefs (paper Sec. V-A), and a registry by name.

Every strategy *is* a :class:`~ecaaf.planning.belief.PlannerBelief` (obstacles, speed limit,
NLoS at points) plus two hooks the mission loop calls: :meth:`observe_map` with the cells the
explored map just changed, and :meth:`observe_csi` with a CSI-based link-state report. They are
adapters: the radio map, the link budget, the LoS model and the offloading model are passed in
as objects/callables, so this module imports none of them.

- **baseline** — obstacles: its own explored map. Link: the Al-Hourani probabilistic LoS model
  by elevation angle ``theta = atan(|z_uav - z_bs| / d_2d)`` (degrees) of the link to the
  serving BS; expected capacity ``P_LoS C(LoS) + (1 - P_LoS) C(NLoS)``; NLoS = ``1 - P_LoS``.
  Ignores CSI (the paper's baseline does not estimate link states).
- **ecaaf** — obstacles: its explored map; link: the radio map built from that map (serving BS,
  sticky CSI NLoS corrections), NLoS = the map's state is NLOS (assumed-LoS counts as LoS, as in
  the paper: unknown space is assumed LoS until CSI says otherwise).
- **globemap** — obstacles: the true map; link: the true-map radio map for *all* BSs, so the
  speed also accounts for downlink interference: ``speed(C_up, SINR_dl)`` with the SINR of the
  serving BS against every other BS (the paper: flying towards a non-serving BS degrades the
  downlink, delays SLAM feedback and lowers the speed).

**Handover** (``[handover] mode = "a3"``): the mission hands the UAV over between BSs and calls
each strategy's ``switch_serving_bs(b)``; the link belief then moves to the new serving BS
(Baseline: its P_LoS model of the new BS; ECAAF: its radio map of the new BS; GlobeMap: the
true map's), and the planner's link term takes the **best BS per location** from the
strategy's own knowledge (``predicted_best_bs``): the speed limit of the BS that would allow
the highest speed there, and that BS's NLoS. Baseline predicts it for every BS with its P_LoS
model, ECAAF over the BSs it has heard (``observe_stations``) with its radio maps of them,
GlobeMap over all BSs with the true map. Built with none of these (``mode = "fixed"``), every
strategy plans on its one serving BS exactly as before.

The speed model ``speed_model(uplink_capacity_bps, downlink_sinr_db | None, downlink_los=None)
-> m/s`` is the offloading model (capacity -> update rate -> speed, ``ecaaf.offload.model``); the
baseline and ECAAF pass ``None`` for the SINR they cannot predict; GlobeMap also passes the serving
link's true state, which sets the fading of a feature message's delivery (Rician in LoS).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from ecaaf.config import MissionConfig
from ecaaf.errors import InputError
from ecaaf.mapping.explored import ExploredMap
from ecaaf.planning.belief import FloatArray

#: Link-state code of the radio map (``ecaaf.geometry.los.NLOS``).
NLOS_CODE = 2

SpeedModel = Callable[..., FloatArray]  # (uplink_bps, downlink_sinr_db | None, downlink_los=None)
LosProbability = Callable[[FloatArray], FloatArray]  # elevation_deg -> P_LoS
CapacityModel = Callable[[FloatArray, FloatArray, FloatArray], FloatArray]  # (bs_xyz, uav_xyz, los) -> bps
SinrModel = Callable[[FloatArray, FloatArray], FloatArray]  # (gain_serving_db, gain_interferers_db) -> dB


class RadioMapLike(Protocol):
    """The part of ``ecaaf.mapping.radiomap.RadioMap`` the strategies use."""

    def query(self, b: int, xyz: FloatArray) -> Any: ...  # .state, .gain_db, .capacity_bps


class Strategy(Protocol):
    """A planner belief with a name and the hooks through which it learns.

    Optional hooks, called by the mission only where a strategy has them (the ``ecaaf-plus``
    explorers of :mod:`ecaaf.planning.explorer` do): ``planning_config(planning) ->
    PlanningConfig`` (the planning section it plans with), ``observe_link(uav_xyz_m,
    speed_limit_mps, inferred_los, dt_s)`` (each step: the speed limit the link allowed and the
    last CSI verdict, None before the first) and ``camera_yaw_rad(uav_xyz_m, velocity_mps,
    route_m, default_yaw_rad) -> rad`` (each frame: the camera's heading; ``route_m`` the plan's
    positions from the stage reached, None without a plan; the default looks along the velocity).
    With handover (``[handover] mode = "a3"``): ``switch_serving_bs(b)`` (the UAV is now served
    by BS ``b``), ``observe_stations(heard)`` (each step: a bool per BS, measured above the
    detection floor) and ``predicted_best_bs(xyz_m)`` (the BS it expects to be best per point).

    Optional for its users (the Gymnasium environment's radio patches cache on it):
    ``belief_version``, a hashable that changes whenever ``predicted_speed_limit_mps`` or
    ``predicted_nlos`` may answer differently at some point (None: not tracked).
    """

    name: str

    @property
    def cell_m(self) -> float: ...
    @property
    def obstacle_heights_m(self) -> FloatArray: ...
    def predicted_speed_limit_mps(self, xyz_m: FloatArray) -> FloatArray: ...
    def predicted_nlos(self, xyz_m: FloatArray) -> FloatArray: ...
    def observe_map(self, changed_ix: Any, changed_iy: Any) -> None: ...
    def observe_csi(self, uav_xyz_m: FloatArray, inferred_los: Any) -> None: ...


def _flat(xyz_m: FloatArray) -> tuple[FloatArray, tuple[int, ...]]:
    p = np.asarray(xyz_m, dtype=float)
    return p.reshape(-1, 3), p.shape[:-1]


@dataclass(eq=False)
class _ExploringBelief:
    """Obstacles from the strategy's own explored map (Baseline and ECAAF)."""

    explored: ExploredMap

    @property
    def cell_m(self) -> float:
        return self.explored.cell_m

    @property
    def obstacle_heights_m(self) -> FloatArray:
        return self.explored.lower_m

    def cautious_heights_m(self, margin_m: float, window: tuple[slice, slice] | None = None) -> FloatArray:
        """The cautious raster of :func:`cautious_heights_m` (the planner uses it near the UAV),
        on the cells ``window`` only when given."""
        return cautious_heights_m(self.explored, margin_m, window)

    @property
    def observed_mask(self) -> Any:
        """(nx, ny) cells with any evidence (the planner keeps its next stages inside them)."""
        return self.explored.observed


#: Queries of at least this many points are memoised by the beliefs that are fixed functions of
#: position (the time-to-go field's 50 k cell centres); smaller ones (warm starts) pass through.
MEMO_MIN_POINTS = 1024


def _memoised(
    memo: dict[str, tuple[FloatArray, FloatArray]],
    key: str,
    xyz_m: FloatArray,
    compute: Callable[[FloatArray], FloatArray],
) -> FloatArray:
    """``compute(xyz_m)``, reusing the last large query's result for the same points (read-only)."""
    p = np.asarray(xyz_m, dtype=float)
    if p.size < 3 * MEMO_MIN_POINTS:
        return compute(p)
    last = memo.get(key)
    if last is not None and last[0].shape == p.shape and np.array_equal(last[0], p):
        return last[1]
    value = np.asarray(compute(p))
    value.flags.writeable = False
    memo[key] = (p.copy(), value)
    return value


def _best_station(
    speeds_mps: list[FloatArray], nlos: list[FloatArray], stations: NDArray[np.intp], shape: tuple[int, ...]
) -> tuple[FloatArray, NDArray[np.intp], FloatArray]:
    """(speed limit, BS, NLoS) of the station with the highest speed limit per point, from each
    candidate station's (n,) speed limits and NLoS; ``stations`` names the candidates."""
    k = np.argmax(np.stack(speeds_mps), axis=0)
    cols = np.arange(k.size)
    best = np.asarray(stations, dtype=np.intp)[k]
    return (
        np.stack(speeds_mps)[k, cols].reshape(shape),
        best.reshape(shape),
        np.stack(nlos)[k, cols].reshape(shape),
    )


@dataclass(eq=False)
class BaselineStrategy(_ExploringBelief):
    """The Al-Hourani belief: speed limit and NLoS are fixed functions of position, so the field's
    periodic refresh of its 50 k cells (~25 ms of Al-Hourani capacity) is answered from a memo."""

    serving_bs_m: FloatArray
    los_probability: LosProbability
    uplink_capacity_bps: CapacityModel
    speed_model: SpeedModel
    name: str = "baseline"
    #: Every BS (n_bs, 3) when the UAV is handed over (a3): the link term takes the best BS.
    stations_m: FloatArray | None = None
    serving_bs: int = 0  # the index of serving_bs_m in stations_m (used with stations_m)
    _memo: dict[str, tuple[FloatArray, FloatArray]] = field(default_factory=dict, init=False, repr=False)

    @property
    def belief_version(self) -> int:
        """The link belief changes only with the serving BS (fixed functions of position)."""
        return self.serving_bs

    def los_probability_at(self, xyz_m: FloatArray) -> FloatArray:
        """Al-Hourani P_LoS by the elevation angle to the serving BS."""
        return self._los_probability(xyz_m)

    def switch_serving_bs(self, b: int) -> None:
        """Handed over to BS ``b`` (index into ``stations_m``)."""
        if self.stations_m is None or not 0 <= b < len(self.stations_m):
            raise InputError(f"baseline: BS {b} is not one of the stations it was given")
        self.serving_bs, self.serving_bs_m = b, np.asarray(self.stations_m[b], dtype=float)

    def serving_nlos(self, xyz_m: FloatArray) -> FloatArray:
        """Predicted NLoS probability of the link to the serving BS (the trace's prediction)."""
        return 1.0 - self._los_probability(xyz_m)

    def _los_probability(self, xyz_m: FloatArray, bs_m: FloatArray | None = None) -> FloatArray:
        p, shape = _flat(xyz_m)
        bs = np.asarray(self.serving_bs_m if bs_m is None else bs_m, dtype=float).reshape(3)
        d2d = np.hypot(p[:, 0] - bs[0], p[:, 1] - bs[1])
        elev_deg = np.degrees(np.arctan2(np.abs(p[:, 2] - bs[2]), d2d))
        return np.clip(np.asarray(self.los_probability(elev_deg), dtype=float), 0.0, 1.0).reshape(shape)

    def predicted_speed_limit_mps(self, xyz_m: FloatArray) -> FloatArray:
        if self.stations_m is not None:
            return _memoised(self._memo, "speed", xyz_m, lambda p: self._best(p)[0])
        return _memoised(self._memo, "speed", xyz_m, self._speed_limit)

    def predicted_best_bs(self, xyz_m: FloatArray) -> NDArray[np.intp]:
        """The BS whose predicted speed limit is the highest at each point (a3 only)."""
        return self._best(xyz_m)[1]

    def _best(self, xyz_m: FloatArray) -> tuple[FloatArray, NDArray[np.intp], FloatArray]:
        """(speed limit, BS, NLoS probability) of the best BS per point over ``stations_m``."""
        if self.stations_m is None:
            raise InputError("baseline: the best BS per location needs stations_m (handover mode a3)")
        p, shape = _flat(xyz_m)
        bss = np.asarray(self.stations_m, dtype=float).reshape(-1, 3)
        speeds = [self._speed_limit(p, bs) for bs in bss]
        nlos = [1.0 - self._los_probability(p, bs) for bs in bss]
        return _best_station(speeds, nlos, np.arange(len(bss)), shape)

    def _speed_limit(self, xyz_m: FloatArray, bs_m: FloatArray | None = None) -> FloatArray:
        p, shape = _flat(xyz_m)
        prob = self._los_probability(p, bs_m)
        n = len(p)
        # One call for both states (the capacity model is elementwise): half the per-call work.
        both = np.concatenate([p, p])
        bs = np.broadcast_to(np.asarray(self.serving_bs_m if bs_m is None else bs_m, dtype=float), both.shape)
        los = np.zeros(2 * n, dtype=bool)
        los[:n] = True
        c = np.asarray(self.uplink_capacity_bps(bs, both, los), dtype=np.float64)
        c_los, c_nlos = c[:n], c[n:]
        expected = prob * c_los + (1 - prob) * c_nlos
        return np.asarray(self.speed_model(expected, None), dtype=float).reshape(shape)

    def predicted_nlos(self, xyz_m: FloatArray) -> FloatArray:
        if self.stations_m is not None:
            return _memoised(self._memo, "nlos", xyz_m, lambda p: self._best(p)[2])
        return _memoised(self._memo, "nlos", xyz_m, lambda p: 1.0 - self._los_probability(p))

    def observe_map(self, changed_ix: Any, changed_iy: Any) -> None:
        """Obstacles are read live from the explored map; nothing to update."""

    def observe_csi(self, uav_xyz_m: FloatArray, inferred_los: Any) -> None:
        """The baseline does not estimate link states (paper Sec. V-A)."""


@dataclass(eq=False)
class EcaafStrategy(_ExploringBelief):
    radio_map: Any  # RadioMapLike with update(explored, ix, iy) and apply_csi(b, xyz, los)
    serving_bs: int
    speed_model: SpeedModel
    name: str = "ecaaf"
    #: The BSs heard so far when the UAV is handed over (a3; the radio map has tables of every
    #: BS, each through a beam aimed at it): the link term takes the best of them. None: fixed.
    heard: set[int] | None = None

    @property
    def belief_version(self) -> tuple[int, int, int] | None:
        """(serving BS, BSs heard, the radio map's tables version): the link belief is the
        radio map's table answers for those BSs (None: a radio map that keeps no version)."""
        tables = getattr(self.radio_map, "tables_version", None)
        if tables is None:
            return None
        return (self.serving_bs, -1 if self.heard is None else len(self.heard), int(tables))

    def switch_serving_bs(self, b: int) -> None:
        """Handed over to BS ``b``: the link belief is its radio map of ``b`` from now on."""
        if self.heard is None:
            raise InputError("ecaaf: built for one fixed serving BS (handover mode 'fixed')")
        self.serving_bs = b
        self.heard.add(b)

    def observe_stations(self, heard: Any) -> None:
        """The BSs whose reference signals the UAV measured at this step (a3)."""
        if self.heard is not None:
            self.heard.update(int(b) for b in np.flatnonzero(np.asarray(heard, dtype=bool)))

    def predicted_speed_limit_mps(self, xyz_m: FloatArray) -> FloatArray:
        if self.heard is not None:
            return self._best(xyz_m)[0]
        p, shape = _flat(xyz_m)
        q = self.radio_map.query(self.serving_bs, p)
        return np.asarray(
            self.speed_model(np.asarray(q.capacity_bps, dtype=float), None), dtype=float
        ).reshape(shape)

    def predicted_nlos(self, xyz_m: FloatArray) -> FloatArray:
        if self.heard is not None:
            return self._best(xyz_m)[2]
        p, shape = _flat(xyz_m)
        q = self.radio_map.query(self.serving_bs, p)
        return (np.asarray(q.state) == NLOS_CODE).astype(float).reshape(shape)

    def predicted_best_bs(self, xyz_m: FloatArray) -> NDArray[np.intp]:
        """The heard BS whose radio map predicts the highest speed limit at each point (a3)."""
        return self._best(xyz_m)[1]

    def _best(self, xyz_m: FloatArray) -> tuple[FloatArray, NDArray[np.intp], FloatArray]:
        if self.heard is None:
            raise InputError("ecaaf: the best BS per location needs handover mode 'a3'")
        p, shape = _flat(xyz_m)
        bss = sorted(self.heard | {self.serving_bs})
        speeds, nlos = [], []
        for b in bss:
            q = self.radio_map.query(b, p)
            speeds.append(
                np.asarray(self.speed_model(np.asarray(q.capacity_bps, dtype=float), None), dtype=float)
            )
            nlos.append((np.asarray(q.state) == NLOS_CODE).astype(float))
        return _best_station(speeds, nlos, np.asarray(bss, dtype=np.intp), shape)

    def observe_map(self, changed_ix: Any, changed_iy: Any) -> None:
        self.radio_map.update(self.explored, changed_ix, changed_iy)

    def observe_csi(self, uav_xyz_m: FloatArray, inferred_los: Any) -> None:
        self.radio_map.apply_csi(self.serving_bs, uav_xyz_m, inferred_los)


@dataclass(eq=False)
class GlobeMapStrategy:
    """The true map and all BSs: fixed functions of position, memoised for the field's cells
    (three radio-map queries and the SINR per refresh) like the baseline's."""

    true_map: ExploredMap
    radio_map: RadioMapLike  # built on the true map, all BSs
    serving_bs: int
    n_stations: int
    speed_model: SpeedModel
    downlink_sinr_db: SinrModel
    name: str = "globemap"
    #: One true-map radio map per BS, each with the UAV's beam aimed at that BS (all BSs' tables)
    #: when the UAV is handed over (a3): the link term takes the best BS. None: fixed.
    radio_maps: tuple[RadioMapLike, ...] | None = None
    _memo: dict[str, tuple[FloatArray, FloatArray]] = field(default_factory=dict, init=False, repr=False)

    @property
    def belief_version(self) -> int:
        """The link belief changes only with the serving BS (the true map's, fixed)."""
        return self.serving_bs

    def switch_serving_bs(self, b: int) -> None:
        """Handed over to BS ``b``: its radio map (beam aimed at ``b``) from now on."""
        if self.radio_maps is None or not 0 <= b < len(self.radio_maps):
            raise InputError(f"globemap: no radio map aimed at BS {b} (handover mode 'a3' builds them)")
        self.serving_bs, self.radio_map = b, self.radio_maps[b]

    def predicted_best_bs(self, xyz_m: FloatArray) -> NDArray[np.intp]:
        """The BS whose true-map speed limit is the highest at each point (a3)."""
        return self._best(xyz_m)[1]

    def _best(self, xyz_m: FloatArray) -> tuple[FloatArray, NDArray[np.intp], FloatArray]:
        if self.radio_maps is None:
            raise InputError("globemap: the best BS per location needs handover mode 'a3'")
        p, shape = _flat(xyz_m)
        speeds = [self._speed_limit(p, b) for b in range(self.n_stations)]
        nlos = [self._nlos(p, b) for b in range(self.n_stations)]
        return _best_station(speeds, nlos, np.arange(self.n_stations), shape)

    @property
    def cell_m(self) -> float:
        return self.true_map.cell_m

    @property
    def obstacle_heights_m(self) -> FloatArray:
        return self.true_map.lower_m

    def _map_of(self, serving: int | None) -> RadioMapLike:
        """The radio map with the beam aimed at ``serving`` (None: the serving BS)."""
        return self.radio_map if serving is None or self.radio_maps is None else self.radio_maps[serving]

    def downlink_sinr_at(self, xyz_m: FloatArray, serving: int | None = None) -> FloatArray:
        p, shape = _flat(xyz_m)
        s = self.serving_bs if serving is None else serving
        rm = self._map_of(serving)
        gains = [np.asarray(rm.query(b, p).gain_db, dtype=float) for b in range(self.n_stations)]
        others = [g for b, g in enumerate(gains) if b != s]
        interferers = np.stack(others) if others else np.full((1, len(p)), -np.inf)
        return np.asarray(self.downlink_sinr_db(gains[s], interferers), dtype=float).reshape(shape)

    def predicted_speed_limit_mps(self, xyz_m: FloatArray) -> FloatArray:
        if self.radio_maps is not None:
            return _memoised(self._memo, "speed", xyz_m, lambda p: self._best(p)[0])
        return _memoised(self._memo, "speed", xyz_m, self._speed_limit)

    def _speed_limit(self, xyz_m: FloatArray, serving: int | None = None) -> FloatArray:
        p, shape = _flat(xyz_m)
        q = self._map_of(serving).query(self.serving_bs if serving is None else serving, p)
        cap = np.asarray(q.capacity_bps, dtype=float)
        sinr = self.downlink_sinr_at(p, serving)
        los = np.asarray(q.state) != NLOS_CODE
        return np.asarray(self.speed_model(cap, sinr, downlink_los=los), dtype=float).reshape(shape)

    def predicted_nlos(self, xyz_m: FloatArray) -> FloatArray:
        if self.radio_maps is not None:
            return _memoised(self._memo, "nlos", xyz_m, lambda p: self._best(p)[2])
        return _memoised(self._memo, "nlos", xyz_m, self._nlos)

    def _nlos(self, xyz_m: FloatArray, serving: int | None = None) -> FloatArray:
        p, shape = _flat(xyz_m)
        b = self.serving_bs if serving is None else serving
        return (np.asarray(self._map_of(serving).query(b, p).state) == NLOS_CODE).astype(float).reshape(shape)

    def observe_map(self, changed_ix: Any, changed_iy: Any) -> None:
        """GlobeMap already knows the whole city."""

    def observe_csi(self, uav_xyz_m: FloatArray, inferred_los: Any) -> None:
        """GlobeMap's link states come from the true map; CSI adds nothing."""


def cautious_heights_m(
    explored: ExploredMap, margin_m: float, window: tuple[slice, slice] | None = None
) -> FloatArray:
    """The cautious obstacle raster (used near the UAV; ``margin_m`` = the planner's inflation).

    - A wall hit (``lower_m > 0``) counts up to the cell's upper bound: a wall whose top was
      never seen (``upper_m = prior_max_m``) is not to be overflown. The lower bound alone flew
      the UAV over a 73 m building's wall known only to be >= 25 m high (seed 0, ECAAF).
    - A column only crossed above (``lower_m = 0``, ``upper_m < prior_max_m``) counts up to
      ``upper_m - margin_m``, so that once inflated the UAV stays above the height proven free
      there without extra margin: with the lower bound the UAV flew 0.4 m under an unseen 22 m
      roof (seed 0, ECAAF); with the full upper bound the rays that cross every street cell in
      front of the camera made the street ahead of the start a 29 m wall (seed 2).
    - Never-observed cells stay free (optimistic, paper Sec. IV-C); known cells are unchanged.

    ``window``: compute the cells ``lower_m[window]`` only (cell by cell, so the same values;
    the planner needs the cells near the UAV, not the whole raster, at every replan).
    """
    lo, up = explored.lower_m, explored.upper_m
    if window is not None:
        lo, up = lo[window], up[window]
    crossed = np.where(up < explored.prior_max_m - 1e-9, np.maximum(up - margin_m, lo), lo)
    return np.asarray(np.where(lo > 0, np.maximum(up, lo), crossed), dtype=float)


# -- registry -------------------------------------------------------------------------------------
@dataclass
class StrategyInputs:
    """Everything a strategy factory may need; each factory checks the fields it uses."""

    speed_model: SpeedModel
    serving_bs: int
    bs_positions_m: FloatArray  # (n_bs, 3)
    explored: ExploredMap | None = None  # this mission's explored map (baseline, ecaaf)
    true_map: ExploredMap | None = None  # ExploredMap.from_truth(city.heights_m, cell) (globemap)
    los_probability: LosProbability | None = None  # baseline: P_LoS(elevation_deg)
    uplink_capacity_bps: CapacityModel | None = None  # baseline: capacity of a LoS/NLoS link
    explored_radio_map: Any = None  # ecaaf: RadioMap over `explored`, with update/apply_csi
    true_radio_map: Any = None  # globemap: RadioMap over the true map, all BSs
    downlink_sinr_db: SinrModel | None = None  # globemap: SINR(serving gain, interferer gains)
    probabilistic_radio_map: Any = None  # ecaaf-plus: ProbabilisticRadioMap over `explored`, serving BS
    scenario: Any = None  # ecaaf-plus: the Scenario (its settings; never the true city)
    #: Handover mode a3: the strategy follows the serving BS and plans on the best BS per location.
    handover: bool = False
    true_radio_maps: tuple[Any, ...] | None = None  # globemap (a3): one per BS, beam aimed at it
    extra: dict[str, Any] = field(default_factory=dict)  # for user-registered strategies

    def need(self, strategy: str, *names: str) -> list[Any]:
        values = [getattr(self, n) for n in names]
        missing = [n for n, v in zip(names, values, strict=True) if v is None]
        if missing:
            raise InputError(f"strategy {strategy!r} needs StrategyInputs.{', '.join(missing)}")
        return values


StrategyFactory = Callable[[StrategyInputs], Strategy]
_REGISTRY: dict[str, StrategyFactory] = {}


def register_strategy(name: str) -> Callable[[StrategyFactory], StrategyFactory]:
    """Decorator: register a strategy factory under ``name`` for :func:`make_strategy`,
    :func:`ecaaf.run_mission` and a scenario's ``mission.strategies``.

    Args:
        name: the strategy's name (a later registration under the same name replaces it).

    Returns:
        The decorator; it returns the factory unchanged. The factory takes the mission's
        :class:`StrategyInputs` (``inputs.need(name, "explored", ...)`` asks for what it uses)
        and returns a :class:`Strategy` (a belief: obstacle heights m, predicted speed limit m/s,
        predicted NLoS; plus the ``observe_map`` / ``observe_csi`` hooks).
    """

    def deco(factory: StrategyFactory) -> StrategyFactory:
        _REGISTRY[name] = factory
        return factory

    return deco


def known_strategies() -> tuple[str, ...]:
    return tuple(sorted(_REGISTRY))


def make_strategy(name: str, inputs: StrategyInputs) -> Strategy:
    if name not in _REGISTRY:
        raise InputError(f"unknown strategy {name!r}; known: {', '.join(known_strategies())}")
    return _REGISTRY[name](inputs)


def make_strategies(
    mission: MissionConfig, inputs_for: Callable[[str], StrategyInputs]
) -> dict[str, Strategy]:
    """The strategies named in ``mission.strategies``; ``inputs_for(name)`` gives each its inputs
    (its own explored map and radio map: every strategy flies its own mission)."""
    unknown = [n for n in mission.strategies if n not in _REGISTRY]
    if unknown:
        raise InputError(
            f"mission.strategies: unknown strategy {unknown[0]!r}; known: {', '.join(known_strategies())}"
        )
    return {n: make_strategy(n, inputs_for(n)) for n in mission.strategies}


def _serving_xyz(inputs: StrategyInputs) -> FloatArray:
    bs = np.asarray(inputs.bs_positions_m, dtype=float).reshape(-1, 3)
    if not 0 <= inputs.serving_bs < len(bs):
        raise InputError(f"serving_bs {inputs.serving_bs} is not one of the {len(bs)} base stations")
    return np.asarray(bs[inputs.serving_bs])


@register_strategy("baseline")
def _baseline(inputs: StrategyInputs) -> Strategy:
    explored, los, cap = inputs.need("baseline", "explored", "los_probability", "uplink_capacity_bps")
    if inputs.handover:
        bs = np.asarray(inputs.bs_positions_m, dtype=float).reshape(-1, 3)
        return BaselineStrategy(
            explored,
            _serving_xyz(inputs),
            los,
            cap,
            inputs.speed_model,
            stations_m=bs,
            serving_bs=inputs.serving_bs,
        )
    return BaselineStrategy(explored, _serving_xyz(inputs), los, cap, inputs.speed_model)


@register_strategy("ecaaf")
def _ecaaf(inputs: StrategyInputs) -> Strategy:
    explored, rm = inputs.need("ecaaf", "explored", "explored_radio_map")
    _serving_xyz(inputs)
    heard = {inputs.serving_bs} if inputs.handover else None
    return EcaafStrategy(explored, rm, inputs.serving_bs, inputs.speed_model, heard=heard)


@register_strategy("globemap")
def _globemap(inputs: StrategyInputs) -> Strategy:
    n_bs = len(np.asarray(inputs.bs_positions_m).reshape(-1, 3))
    _serving_xyz(inputs)
    if inputs.handover:
        true_map, maps, sinr = inputs.need("globemap", "true_map", "true_radio_maps", "downlink_sinr_db")
        return GlobeMapStrategy(
            true_map,
            maps[inputs.serving_bs],
            inputs.serving_bs,
            n_bs,
            inputs.speed_model,
            sinr,
            radio_maps=maps,
        )
    true_map, rm, sinr = inputs.need("globemap", "true_map", "true_radio_map", "downlink_sinr_db")
    return GlobeMapStrategy(true_map, rm, inputs.serving_bs, n_bs, inputs.speed_model, sinr)
