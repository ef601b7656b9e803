"""What the UAV may assume about the cells it has not seen: the city's stated statistics.

**Heights.** The procedural city (:func:`ecaaf.world.city.generate_manhattan`) draws one height
per building, ``H = clip(R, h_min, h_max)`` with ``R ~ Rayleigh(gamma)`` (ITU-R P.1410; paper
Sec. V-A: gamma = 35 m). With ``S(h) = exp(-h^2 / (2 gamma^2))`` the survival function of R,
the clipped height has

    P(H > h)  = 1 for h < h_min,  S(h) for h_min <= h < h_max,  0 for h >= h_max
    P(H >= h) = 1 for h <= h_min, S(h) for h_min < h <= h_max,  0 for h > h_max

(atoms at h_min and h_max, of mass 1 - S(h_min) and S(h_max)). Given proven bounds
``H in [L, U]`` (an explored map's interval) the conditional CDF is

    P(H <= t | L <= H <= U) = (P(H >= L) - P(H > min(t, U))) / (P(H >= L) - P(H > U))   (t >= L)

and 0 for t < L; both terms in survival form, accurate in the tail. Where the bounds hold no
prior mass (evidence the prior calls impossible, e.g. a roof proven below h_min), H is taken
uniform on [L, U] (a point mass where L = U): the bounds are proven, the prior is not.

**Independence unit.** Cells of one building share its height, so blocking by two cells of
one building is not independent. The unit of independence is the *lot*, the building footprint
the generator draws one height for:

- ``layout = "lots"`` (the street grid is known, as for the procedural Manhattan city: its
  lots are :func:`ecaaf.world.city.manhattan_layout` of the scenario's W and S on both axes):
  each lot's height is an independent draw; every cell of lot g has the lot's height, and a
  cell of no lot (a street) is bare ground. Evidence on any cell of a lot conditions the whole
  lot: ``H_g in [L_g, U_g]`` with ``L_g`` the largest proven lower bound and ``U_g`` the
  smallest proven upper bound over its cells (matter wins: ``U_g >= L_g``), also capped at the
  height of a base station standing in the lot (a BS antenna is never inside a building).
- ``layout = "poisson"`` (no street grid known, e.g. imported footprints): buildings are
  crossed along a ray's horizontal projection as a Poisson process of the ITU-R P.1410 rate
  ``lambda = sqrt(alpha beta) / 1000`` per metre (alpha = built-up fraction, beta = buildings per
  km^2), each with an independent height of the law above; a building is counted where it is
  crossed (its width neglected), see :mod:`ecaaf.mapping.plosmap.map`.

Either way a cell's *effective* height is the model's height clamped into the cell's proven
interval ``[lower_m, upper_m]``, so every explored bound is honoured exactly and a fully known
map gives the exact map-based LoS.

:meth:`CityPrior.sample_heights` draws whole cities from the lots model with the known part
fixed (for Monte Carlo checks).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numba
import numpy as np
from numpy.typing import NDArray

from ecaaf.config import Scenario
from ecaaf.errors import InputError
from ecaaf.world.city import manhattan_layout
from ecaaf.world.stations import BaseStation

Layout = Literal["lots", "poisson"]

#: Group code of a cell in no lot (a street under the lots layout; every cell under Poisson).
NO_LOT = -1


# -- the clipped Rayleigh law (scalar, compiled: the map's kernel calls these per crossing) --------
@numba.njit(cache=True, inline="always")
def survival_gt(h: float, gamma: float, h_min: float, h_max: float) -> float:
    """P(H > h) of ``H = clip(Rayleigh(gamma), h_min, h_max)``."""
    if h < h_min:
        return 1.0
    if h >= h_max:
        return 0.0
    return math.exp(-0.5 * (h / gamma) ** 2)


@numba.njit(cache=True, inline="always")
def survival_ge(h: float, gamma: float, h_min: float, h_max: float) -> float:
    """P(H >= h) of ``H = clip(Rayleigh(gamma), h_min, h_max)``."""
    if h <= h_min:
        return 1.0
    if h > h_max:
        return 0.0
    return math.exp(-0.5 * (h / gamma) ** 2)


@numba.njit(cache=True, inline="always")
def conditional_cdf(t: float, lo: float, hi: float, gamma: float, h_min: float, h_max: float) -> float:
    """P(H <= t | lo <= H <= hi) (module docstring; uniform on [lo, hi] where the prior has no mass)."""
    if t < lo:
        return 0.0
    if t >= hi:
        return 1.0
    top = survival_ge(lo, gamma, h_min, h_max)
    mass = top - survival_gt(hi, gamma, h_min, h_max)
    if mass > 0.0:
        p = (top - survival_gt(t, gamma, h_min, h_max)) / mass
        return min(max(p, 0.0), 1.0)
    return (t - lo) / (hi - lo)  # here lo <= t < hi, so hi > lo


@numba.njit(cache=True)
def _conditional_quantile(u: float, lo: float, hi: float, gamma: float, h_min: float, h_max: float) -> float:
    """The smallest h in [lo, hi] with P(H <= h | lo <= H <= hi) >= u (inverse of :func:`conditional_cdf`)."""
    top = survival_ge(lo, gamma, h_min, h_max)
    mass = top - survival_gt(hi, gamma, h_min, h_max)
    if not mass > 0.0:
        return lo + u * (hi - lo)
    target = top - u * mass  # P(H > h) <= target
    start = max(lo, h_min)
    if survival_gt(start, gamma, h_min, h_max) <= target:
        return start  # the atom at h_min, or lo itself
    if target <= 0.0:
        return min(h_max, hi)
    h = gamma * math.sqrt(-2.0 * math.log(target))
    return min(max(h, start), min(h_max, hi))


@numba.njit(cache=True)
def _sample_lots(
    u: NDArray[np.float64],
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
    gamma: float,
    h_min: float,
    h_max: float,
    out: NDArray[np.float64],
) -> None:
    for g in range(u.shape[0]):
        out[g] = _conditional_quantile(u[g], lo[g], hi[g], gamma, h_min, h_max)


@dataclass(frozen=True, eq=False)
class HeightPrior:
    """``H = clip(Rayleigh(gamma_m), min_m, max_m)``: the procedural city's building heights."""

    gamma_m: float
    min_m: float
    max_m: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.gamma_m) and self.gamma_m > 0):
            raise InputError(f"height prior gamma_m must be positive (got {self.gamma_m})")
        if not (0 <= self.min_m < self.max_m and math.isfinite(self.max_m)):
            raise InputError(f"height prior needs 0 <= min_m < max_m (got {self.min_m}, {self.max_m})")

    def cdf_given(
        self, t_m: NDArray[np.float64], lower_m: NDArray[np.float64], upper_m: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """P(H <= t | lower <= H <= upper), elementwise (broadcast)."""
        t, lo, hi = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64) for a in (t_m, lower_m, upper_m)))
        out = np.empty(t.shape)
        flat = out.reshape(-1)
        for k, (a, b, c) in enumerate(zip(t.ravel(), lo.ravel(), hi.ravel(), strict=True)):
            flat[k] = conditional_cdf(float(a), float(b), float(c), self.gamma_m, self.min_m, self.max_m)
        return out


@dataclass(frozen=True, eq=False)
class CityPrior:
    """The prior over unexplored cells (module docstring).

    ``lots`` (nx, ny) int32: the lot of each cell, :data:`NO_LOT` for streets (``layout =
    "lots"``; all :data:`NO_LOT` under ``"poisson"``). ``lot_cap_m`` (n_lots,): a proven upper
    bound of each lot's height besides the map's (a base station's antenna height, else +inf).
    ``crossing_rate_per_m``: the Poisson layout's buildings crossed per metre.
    """

    height: HeightPrior
    layout: Layout
    lots: NDArray[np.int32]
    lot_cap_m: NDArray[np.float64]
    crossing_rate_per_m: float

    def __post_init__(self) -> None:
        if self.layout not in ("lots", "poisson"):
            raise InputError(f"city prior layout must be 'lots' or 'poisson' (got {self.layout!r})")
        if self.lots.ndim != 2 or self.lots.dtype != np.int32:
            raise InputError("city prior lots must be a 2-D int32 raster")
        n = int(self.lots.max()) + 1 if self.lots.size else 0
        if self.lots.size and int(self.lots.min()) < NO_LOT:
            raise InputError(f"city prior lots must be >= {NO_LOT}")
        if self.lot_cap_m.shape != (n,):
            raise InputError(f"city prior lot_cap_m must have one entry per lot ({n})")
        if self.layout == "poisson" and n:
            raise InputError("city prior with layout 'poisson' has no lots")
        if not (math.isfinite(self.crossing_rate_per_m) and self.crossing_rate_per_m >= 0):
            raise InputError(f"city prior crossing_rate_per_m must be >= 0 (got {self.crossing_rate_per_m})")

    @property
    def n_lots(self) -> int:
        return int(self.lot_cap_m.shape[0])

    @classmethod
    def from_scenario(
        cls, scenario: Scenario, stations: Sequence[BaseStation] = (), layout: Layout | None = None
    ) -> CityPrior:
        """The scenario's statistics: ``"lots"`` for the procedural city (its street grid follows
        from the area and alpha/beta), ``"poisson"`` for an imported one (``layout`` overrides)."""
        area, cc = scenario.area, scenario.city
        height = HeightPrior(cc.height_scale_m, cc.height_min_m, cc.height_max_m)
        nx, ny = round(area.size_x_m / area.cell_m), round(area.size_y_m / area.cell_m)
        chosen: Layout = layout if layout is not None else ("lots" if cc.source == "manhattan" else "poisson")
        if chosen not in ("lots", "poisson"):
            raise InputError(f"city prior layout must be 'lots' or 'poisson' (got {chosen!r})")
        rate = math.sqrt(cc.built_up_fraction * cc.buildings_per_km2) / 1000.0
        if chosen == "poisson":
            return cls(height, "poisson", np.full((nx, ny), NO_LOT, np.int32), np.empty(0), rate)
        xs = manhattan_layout(area.size_x_m, area.cell_m, cc.building_width_m, cc.street_width_m)
        ys = manhattan_layout(area.size_y_m, area.cell_m, cc.building_width_m, cc.street_width_m)
        lots = np.full((nx, ny), NO_LOT, np.int32)
        for a, (i0, i1) in enumerate(xs):
            for b, (j0, j1) in enumerate(ys):
                lots[i0:i1, j0:j1] = a * len(ys) + b
        return cls.with_lots(height, lots, area.cell_m, stations, rate)

    @classmethod
    def with_lots(
        cls,
        height: HeightPrior,
        lots: NDArray[np.integer],
        cell_m: float,
        stations: Sequence[BaseStation] = (),
        crossing_rate_per_m: float = 0.0,
    ) -> CityPrior:
        """A lots prior on any lot raster (ids 0..n-1, :data:`NO_LOT` = street), each lot capped
        below the antenna of any station standing on it."""
        raster = np.ascontiguousarray(lots, dtype=np.int32)
        n = int(raster.max()) + 1 if raster.size else 0
        cap = np.full(n, np.inf)
        nx, ny = raster.shape
        for st in stations:
            # every cell whose closed square holds the BS: a lot there is under the antenna
            for i in {math.floor(st.x_m / cell_m), math.ceil(st.x_m / cell_m) - 1}:
                for j in {math.floor(st.y_m / cell_m), math.ceil(st.y_m / cell_m) - 1}:
                    if 0 <= i < nx and 0 <= j < ny and raster[i, j] != NO_LOT:
                        g = int(raster[i, j])
                        cap[g] = min(cap[g], st.z_m)
        return cls(height, "lots", raster, cap, float(crossing_rate_per_m))

    # -- conditioning and sampling -------------------------------------------------------------
    def lot_bounds(
        self, lower_m: NDArray[np.float64], upper_m: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Each lot's conditioning interval ``[L_g, U_g]`` from an explored map's bounds."""
        n = self.n_lots
        lo = np.zeros(n)
        hi = np.full(n, np.inf)
        ids = self.lots.ravel()
        inside = ids != NO_LOT
        np.maximum.at(lo, ids[inside], np.asarray(lower_m, dtype=np.float64).ravel()[inside])
        np.minimum.at(hi, ids[inside], np.asarray(upper_m, dtype=np.float64).ravel()[inside])
        hi = np.maximum(np.minimum(hi, self.lot_cap_m), lo)
        return lo, hi

    def sample_heights(
        self, lower_m: NDArray[np.float64], upper_m: NDArray[np.float64], rng: np.random.Generator, n: int = 1
    ) -> NDArray[np.float64]:
        """``n`` cities (n, nx, ny) from the lots model given the explored bounds: each lot's
        height from its conditional law, streets bare ground, every cell then clamped into its
        own proven interval (a no-op for bounds consistent with the model)."""
        if self.layout != "lots":
            raise InputError("sample_heights needs the 'lots' layout (the Poisson layout has no raster)")
        lo, hi = self.lot_bounds(lower_m, upper_m)
        lower = np.asarray(lower_m, dtype=np.float64)
        upper = np.asarray(upper_m, dtype=np.float64)
        out = np.empty((n, *self.lots.shape))
        h = self.height
        lot_h = np.empty(self.n_lots)
        street = self.lots == NO_LOT
        for k in range(n):
            _sample_lots(rng.random(self.n_lots), lo, hi, h.gamma_m, h.min_m, h.max_m, lot_h)
            city = np.where(street, 0.0, lot_h[np.maximum(self.lots, 0)])
            out[k] = np.clip(city, lower, upper)
        return out
