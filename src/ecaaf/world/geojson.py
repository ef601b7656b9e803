"""City import/export as GeoJSON in the scenario's local metric frame.

Coordinates are metres in the area frame (origin at the area's south-west corner, x east,
y north), not longitude/latitude: reproject real footprints first (e.g. with a local UTM CRS).
Buildings are ``Polygon``/``MultiPolygon`` features with a numeric height property (default
``"height"``, m); base stations are ``Point`` features with ``"kind": "base_station"`` and a
``"z_m"`` property. Import rasterises polygons by cell centre (a cell belongs to a polygon when
its centre lies inside) and rebuilds exact cell-aligned boxes from the raster.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TypeGuard

import numpy as np
from matplotlib.path import Path as MplPath
from numpy.typing import NDArray

from ecaaf.config import Scenario
from ecaaf.errors import InputError
from ecaaf.io import atomic_write_text
from ecaaf.world.city import City, boxes_from_raster
from ecaaf.world.stations import BaseStation, place_stations

log = logging.getLogger(__name__)


def city_to_geojson(city: City) -> dict[str, Any]:
    features: list[dict[str, Any]] = []
    for k, (x0, y0, x1, y1, h) in enumerate(city.boxes):
        ring = [[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]]
        features.append(
            {
                "type": "Feature",
                "id": f"building-{k}",
                "geometry": {
                    "type": "Polygon",
                    "coordinates": [[[float(a), float(b)] for a, b in ring]],
                },
                "properties": {"kind": "building", "height": float(h)},
            }
        )
    for bs in city.stations:
        features.append(
            {
                "type": "Feature",
                "id": f"bs-{bs.index}",
                "geometry": {"type": "Point", "coordinates": [bs.x_m, bs.y_m]},
                "properties": {"kind": "base_station", "index": bs.index, "z_m": bs.z_m},
            }
        )
    sx, sy = city.size_m
    return {
        "type": "FeatureCollection",
        "ecaaf": {
            "frame": "local metric, origin at area corner",
            "cell_m": city.cell_m,
            "size_m": [sx, sy],
        },
        "features": features,
    }


def write_city_geojson(city: City, path: str | Path) -> None:
    atomic_write_text(Path(path), json.dumps(city_to_geojson(city), indent=1))


#: Most positions a ring may have: building footprints have tens; the self-intersection check
#: is quadratic in them.
MAX_RING_POSITIONS = 10_000
#: A ring whose area is below this fraction of its bounding box's squared diagonal is degenerate
#: (collinear positions, rounding noise): zero area.
ZERO_AREA_FRACTION = 1e-12


def _read_ring(ring: Any, where: str) -> list[tuple[float, float]]:
    """A ring's (x, y) positions (a third coordinate is dropped), each checked: numbers, finite."""
    if not isinstance(ring, list) or len(ring) < 3:
        raise InputError(f"{where}: a polygon ring needs at least 3 [x, y] positions")
    if len(ring) > MAX_RING_POSITIONS:
        raise InputError(f"{where}: a ring has {len(ring)} positions; at most {MAX_RING_POSITIONS}")
    out: list[tuple[float, float]] = []
    for pos in ring:
        if not isinstance(pos, list) or len(pos) < 2:
            raise InputError(f"{where}: a polygon ring needs at least 3 [x, y] positions")
        x, y = pos[0], pos[1]
        if type(x) not in (int, float) or type(y) not in (int, float):
            raise InputError(f"{where}: coordinates are not numeric pairs")
        if not (math.isfinite(x) and math.isfinite(y)):
            raise InputError(f"{where}: coordinates contain NaN or infinity")
        out.append((float(x), float(y)))
    return out


def _orient(ax: Any, ay: Any, bx: Any, by: Any, cx: Any, cy: Any) -> Any:
    """Sign of the turn a -> b -> c (> 0 left, < 0 right, 0 collinear), broadcast."""
    return np.sign((bx - ax) * (cy - ay) - (by - ay) * (cx - ax))


def _within(px: Any, py: Any, ax: Any, ay: Any, bx: Any, by: Any) -> Any:
    """Whether p (collinear with segment ab) lies on it."""
    return (
        (np.minimum(ax, bx) <= px)
        & (px <= np.maximum(ax, bx))
        & (np.minimum(ay, by) <= py)
        & (py <= np.maximum(ay, by))
    )


#: Rings up to this many distinct positions are checked in plain Python (faster than numpy there).
SMALL_RING = 48

_FEW = "fewer than 3 distinct positions"
_ZERO = "zero area"
_SPIKE = "self-intersecting (an edge doubles back on the one before)"
_CROSS = "self-intersecting (two edges cross or touch)"


def _distinct_positions(ring: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """The ring's positions without repeats of the one before (and without the closing one)."""
    pts: list[tuple[float, float]] = []
    for p in ring:
        if not pts or p != pts[-1]:
            pts.append(p)
    while len(pts) > 1 and pts[0] == pts[-1]:
        pts.pop()
    return pts


def _sign(v: float) -> int:
    return (v > 0) - (v < 0)


def _turn(a: tuple[float, float], b: tuple[float, float], p: tuple[float, float]) -> int:
    return _sign((b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]))


def _on(p: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> bool:
    return min(a[0], b[0]) <= p[0] <= max(a[0], b[0]) and min(a[1], b[1]) <= p[1] <= max(a[1], b[1])


def _small_ring_problem(pts: list[tuple[float, float]]) -> str | None:
    """:func:`ring_problem` of a few distinct positions, in plain Python (same verdicts)."""
    n = len(pts)
    area2 = sum(pts[i][0] * pts[(i + 1) % n][1] - pts[(i + 1) % n][0] * pts[i][1] for i in range(n))
    xs, ys = [p[0] for p in pts], [p[1] for p in pts]
    diag2 = (max(xs) - min(xs)) ** 2 + (max(ys) - min(ys)) ** 2
    if 0.5 * abs(area2) <= ZERO_AREA_FRACTION * diag2:
        return _ZERO
    for i in range(n):
        p, q, r = pts[i - 1], pts[i], pts[(i + 1) % n]
        if _turn(p, q, r) == 0 and (q[0] - p[0]) * (r[0] - q[0]) + (q[1] - p[1]) * (r[1] - q[1]) < 0:
            return _SPIKE
    for i in range(n):
        a, b = pts[i], pts[(i + 1) % n]
        for j in range(i + 2, n):
            if i == 0 and j == n - 1:
                continue
            c, d = pts[j], pts[(j + 1) % n]
            o1, o2, o3, o4 = _turn(a, b, c), _turn(a, b, d), _turn(c, d, a), _turn(c, d, b)
            if (
                (o1 * o2 < 0 and o3 * o4 < 0)
                or (o1 == 0 and _on(c, a, b))
                or (o2 == 0 and _on(d, a, b))
                or (o3 == 0 and _on(a, c, d))
                or (o4 == 0 and _on(b, c, d))
            ):
                return _CROSS
    return None


def ring_problem(
    ring: Sequence[tuple[float, float]] | NDArray[np.float64], small: int = SMALL_RING
) -> str | None:
    """Why a polygon ring (its positions, closed or not) is not a valid simple polygon: fewer
    than 3 distinct positions, zero area, or two edges that cross, touch or overlap; None for
    a valid ring. Rings of at most ``small`` distinct positions are checked in plain Python,
    larger ones with numpy in blocks of edge pairs (the same tests)."""
    distinct = _distinct_positions([(float(p[0]), float(p[1])) for p in ring])
    if len(distinct) < 3:
        return _FEW
    if len(distinct) <= small:
        return _small_ring_problem(distinct)
    pts = np.asarray(distinct, dtype=np.float64)
    n = len(pts)
    x, y = pts[:, 0], pts[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    area = 0.5 * abs(float(np.sum(x * yn - xn * y)))
    diag2 = float(np.ptp(x) ** 2 + np.ptp(y) ** 2)
    if area <= ZERO_AREA_FRACTION * diag2:
        return _ZERO
    # Adjacent edges meet only at their shared position: a spike doubles back along itself.
    xp, yp = np.roll(x, 1), np.roll(y, 1)
    spike = (_orient(xp, yp, x, y, xn, yn) == 0) & ((x - xp) * (xn - x) + (y - yp) * (yn - y) < 0)
    if np.any(spike):
        return _SPIKE
    # Non-adjacent edges must not meet at all (crossing, touching or overlapping), in row blocks.
    rows = max(1, 1_000_000 // n)
    j = np.arange(n)
    for i0 in range(0, n, rows):
        i = np.arange(i0, min(n, i0 + rows))[:, None]
        pair = (j[None, :] > i + 1) & ~((i == 0) & (j[None, :] == n - 1))
        if not np.any(pair):
            continue
        ax, ay, bx, by = x[i], y[i], xn[i], yn[i]
        cx, cy, dx, dy = x[None, :], y[None, :], xn[None, :], yn[None, :]
        o1, o2 = _orient(ax, ay, bx, by, cx, cy), _orient(ax, ay, bx, by, dx, dy)
        o3, o4 = _orient(cx, cy, dx, dy, ax, ay), _orient(cx, cy, dx, dy, bx, by)
        meet = (o1 * o2 < 0) & (o3 * o4 < 0)
        meet |= (o1 == 0) & _within(cx, cy, ax, ay, bx, by)
        meet |= (o2 == 0) & _within(dx, dy, ax, ay, bx, by)
        meet |= (o3 == 0) & _within(ax, ay, cx, cy, dx, dy)
        meet |= (o4 == 0) & _within(bx, by, cx, cy, dx, dy)
        if np.any(meet & pair):
            return _CROSS
    return None


def _valid_ring(ring: Any, where: str, what: str) -> list[tuple[float, float]]:
    positions = _read_ring(ring, where)
    problem = ring_problem(positions)
    if problem is not None:
        raise InputError(f"{where}: {what} is not a valid polygon: {problem}")
    return positions


def _cell_range(lo_m: float, hi_m: float, cell_m: float, n: int) -> tuple[int, int]:
    """Cells [i0, i1) whose centres may lie in [lo_m, hi_m] (one cell of slack each side)."""
    i0 = math.floor(max(lo_m / cell_m - 0.5, -1.0))
    i1 = math.floor(min(hi_m / cell_m - 0.5, n + 1.0)) + 2
    return max(i0, 0), min(i1, n)


def _number(v: Any) -> TypeGuard[int | float]:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def parse_city_geojson(data: Any, scenario: Scenario) -> City:
    """Validate and rasterise a FeatureCollection onto the scenario's grid.

    Each feature needs a geometry object and ``properties`` that is an object (or null); a
    building's polygons must be valid (:func:`ring_problem`) and its height a number in
    ``(0, city.height_max_m]`` (the explored map's prior bound on any roof). Polygons that reach
    beyond the area are clipped to it (and ignored when wholly outside), with one warning.
    """
    if (
        not isinstance(data, dict)
        or data.get("type") != "FeatureCollection"
        or not isinstance(data.get("features"), list)
    ):
        raise InputError("GeoJSON: expected a FeatureCollection with a 'features' list")
    area = scenario.area
    c = area.cell_m
    nx, ny = round(area.size_x_m / c), round(area.size_y_m / c)
    sx, sy = nx * c, ny * c
    heights = np.zeros((nx, ny), dtype=np.float64)
    x_centres, y_centres = (np.arange(nx) + 0.5) * c, (np.arange(ny) + 0.5) * c
    hprop = scenario.city.geojson_height_property
    h_max = scenario.city.height_max_m
    stations: list[BaseStation] = []
    clipped: list[int] = []
    outside: list[int] = []
    for k, feat in enumerate(data["features"]):
        where = f"GeoJSON feature {k}"
        if not isinstance(feat, dict) or not isinstance(feat.get("geometry"), dict):
            raise InputError(f"{where}: not a Feature with a geometry")
        geom, props = feat["geometry"], feat.get("properties")
        if props is None:
            props = {}
        elif not isinstance(props, dict):
            raise InputError(f"{where}: 'properties' must be an object, got {type(props).__name__}")
        gtype = geom.get("type")
        if gtype == "Point" and props.get("kind") == "base_station":
            coords = geom.get("coordinates")
            if (
                not isinstance(coords, list)
                or len(coords) not in (2, 3)
                or not all(_number(v) for v in coords)
            ):
                raise InputError(f"{where}: a base station's coordinates must be [x, y] numbers")
            z = props.get("z_m", scenario.stations.height_m)
            if not _number(z) or z <= 0:
                raise InputError(f"{where}: base station 'z_m' must be a positive number")
            stations.append(BaseStation(len(stations), float(coords[0]), float(coords[1]), float(z)))
            continue
        if gtype not in ("Polygon", "MultiPolygon"):
            raise InputError(
                f"{where}: geometry type {gtype!r} is not a building; allowed: Polygon, MultiPolygon"
            )
        h = props.get(hprop)
        if not _number(h) or h <= 0:
            raise InputError(f"{where}: missing or invalid '{hprop}' property (a positive number of metres)")
        if h > h_max:
            raise InputError(
                f"{where}: '{hprop}' = {h} m exceeds city.height_max_m ({h_max} m), the bound on any "
                f"roof; allowed: (0, {h_max}]"
            )
        polys = [geom.get("coordinates")] if gtype == "Polygon" else geom.get("coordinates")
        if not isinstance(polys, list) or not polys:
            raise InputError(f"{where}: empty coordinates")
        for poly in polys:
            if not isinstance(poly, list) or not poly:
                raise InputError(f"{where}: a polygon needs at least an outer ring")
            outer = _valid_ring(poly[0], where, "the outer ring")
            holes = [_valid_ring(r, where, f"hole {q}") for q, r in enumerate(poly[1:], 1)]
            xs, ys = [p[0] for p in outer], [p[1] for p in outer]
            x0, x1, y0, y1 = min(xs), max(xs), min(ys), max(ys)
            if x1 < 0 or y1 < 0 or x0 > sx or y0 > sy:
                outside.append(k)
                continue
            if x0 < 0 or y0 < 0 or x1 > sx or y1 > sy:
                clipped.append(k)
            # Only the cells whose centres can lie inside: the bounding box, one cell grown.
            i0, i1 = _cell_range(x0, x1, c, nx)
            j0, j1 = _cell_range(y0, y1, c, ny)
            if i0 >= i1 or j0 >= j1:
                continue
            centres = np.empty((i1 - i0, j1 - j0, 2))
            centres[:, :, 0] = x_centres[i0:i1, None]
            centres[:, :, 1] = y_centres[None, j0:j1]
            flat = centres.reshape(-1, 2)
            inside = MplPath(np.array(outer)).contains_points(flat)
            for hole in holes:
                inside &= ~MplPath(np.array(hole)).contains_points(flat)
            block = heights[i0:i1, j0:j1]
            np.maximum(block, np.where(inside.reshape(block.shape), float(h), 0.0), out=block)
    if clipped or outside:
        log.warning(
            "GeoJSON: %d building polygon(s) reach beyond the area [0, %g] x [0, %g] m and are clipped "
            "to it%s%s",
            len(clipped) + len(outside),
            sx,
            sy,
            f" (first: feature {min(clipped + outside)})",
            f"; {len(outside)} lie wholly outside and are ignored" if outside else "",
        )
    raster = heights
    city = City(c, raster, boxes_from_raster(raster, c))
    if stations:
        sx, sy = city.size_m
        for bs in stations:
            if not (0 <= bs.x_m <= sx and 0 <= bs.y_m <= sy):
                raise InputError(
                    f"GeoJSON base station {bs.index} at ({bs.x_m}, {bs.y_m}) lies outside the area"
                )
            if city.height_at(np.array([bs.x_m, bs.y_m])) >= bs.z_m:
                raise InputError(f"GeoJSON base station {bs.index} lies inside a building")
        return city.with_stations(tuple(stations))
    return city.with_stations(place_stations(city, scenario))


def read_city_geojson(path: str | Path, scenario: Scenario) -> City:
    p = Path(path)
    if not p.is_file():
        raise InputError(f"GeoJSON file not found: {p}")
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise InputError(f"{p}: not valid JSON: {err}") from None
    except RecursionError:
        raise InputError(f"{p}: not valid JSON: arrays or objects nested too deeply") from None
    except OSError as err:
        raise InputError(f"GeoJSON file {p}: {err.strerror or err}") from None
    try:
        return parse_city_geojson(data, scenario)
    except InputError as err:
        raise InputError(f"{p}: {err}") from None
