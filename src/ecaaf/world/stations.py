"""Base-station placement (paper Sec. V-A: three BSs at 25 m; the UAV keeps one serving BS).

Default positions spread the BSs on a circle of radius 0.35 x the area's smaller side around
its centre, then snap each to the nearest street intersection ("street") or the nearest roof
("rooftop", antenna at roof + mast, never below ``stations.height_m``). Explicit positions
are used as given and rejected when they would put the antenna inside a building.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from ecaaf.config import Scenario
from ecaaf.errors import InputError

if TYPE_CHECKING:
    from ecaaf.world.city import City


@dataclass(frozen=True)
class BaseStation:
    index: int
    x_m: float
    y_m: float
    z_m: float

    @property
    def position_m(self) -> NDArray[np.float64]:
        return np.array([self.x_m, self.y_m, self.z_m], dtype=np.float64)


def default_targets(size_x_m: float, size_y_m: float, count: int) -> NDArray[np.float64]:
    """Points the default layout aims at, before snapping (first BS towards +y)."""
    radius = 0.35 * min(size_x_m, size_y_m)
    ang = np.pi / 2 + 2 * np.pi * np.arange(count) / count
    cx, cy = size_x_m / 2, size_y_m / 2
    if count == 1:
        return np.array([[cx, cy]])
    return np.stack([cx + radius * np.cos(ang), cy + radius * np.sin(ang)], axis=1)


def street_intersections(city: City) -> NDArray[np.float64]:
    """Centres of the most open ground cells (street crossings in a Manhattan grid), (k, 2) m."""
    ground = city.heights_m <= 0
    if not ground.any():
        raise InputError("the city has no ground cell to place a base station on")
    clearance = ndimage.distance_transform_edt(ground)
    # Cells beyond the map edge count as open ground, as in the city's surroundings.
    best = clearance.max()
    ix, iy = np.nonzero(clearance >= 0.95 * best)
    return ((np.stack([ix, iy], axis=1) + 0.5) * city.cell_m).astype(np.float64)


def place_stations(city: City, scenario: Scenario) -> tuple[BaseStation, ...]:
    sc = scenario.stations
    out: list[BaseStation] = []
    if sc.positions_m is not None:
        for i, (x, y) in enumerate(sc.positions_m):
            roof = float(city.height_at(np.array([x, y])))
            if sc.placement == "rooftop":
                z = max(sc.height_m, roof + sc.rooftop_mast_m) if roof > 0 else sc.height_m
            else:
                z = sc.height_m
                if roof >= z:
                    raise InputError(
                        f"stations.positions_m[{i}] = ({x}, {y}) puts the BS antenna ({z} m) inside a {roof:.1f} m building"
                    )
            out.append(BaseStation(i, float(x), float(y), float(z)))
        return tuple(out)

    targets = default_targets(*city.size_m, sc.count)
    if sc.placement == "street":
        candidates = street_intersections(city)
        used: set[int] = set()
        for i, t in enumerate(targets):
            d = np.hypot(*(candidates - t).T)
            d[list(used)] = np.inf
            k = int(np.argmin(d))
            used.add(k)
            out.append(BaseStation(i, float(candidates[k, 0]), float(candidates[k, 1]), sc.height_m))
    else:
        boxes = city.boxes
        if len(boxes) == 0:
            raise InputError("stations.placement = 'rooftop' but the city has no building")
        centres = np.stack([(boxes[:, 0] + boxes[:, 2]) / 2, (boxes[:, 1] + boxes[:, 3]) / 2], axis=1)
        used = set()
        for i, t in enumerate(targets):
            d = np.hypot(*(centres - t).T)
            d[list(used)] = np.inf
            k = int(np.argmin(d))
            used.add(k)
            roof = float(city.height_at(centres[k]))
            out.append(
                BaseStation(
                    i,
                    float(centres[k, 0]),
                    float(centres[k, 1]),
                    max(sc.height_m, roof + sc.rooftop_mast_m),
                )
            )
    return tuple(out)
