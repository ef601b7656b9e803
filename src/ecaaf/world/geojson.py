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
import math
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.path import Path as MplPath
from numpy.typing import NDArray

from ecaaf.config import Scenario
from ecaaf.errors import InputError
from ecaaf.io import atomic_write_text
from ecaaf.world.city import City, boxes_from_raster
from ecaaf.world.stations import BaseStation, place_stations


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


def _finite_ring(ring: Any, where: str) -> NDArray[np.float64]:
    try:
        arr = np.asarray(ring, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{where}: coordinates are not numeric pairs") from None
    if arr.ndim != 2 or arr.shape[1] < 2 or arr.shape[0] < 3:
        raise InputError(f"{where}: a polygon ring needs at least 3 [x, y] positions")
    if not np.all(np.isfinite(arr[:, :2])):
        raise InputError(f"{where}: coordinates contain NaN or infinity")
    return arr[:, :2]


def parse_city_geojson(data: Any, scenario: Scenario) -> City:
    """Validate and rasterise a FeatureCollection onto the scenario's grid."""
    if (
        not isinstance(data, dict)
        or data.get("type") != "FeatureCollection"
        or not isinstance(data.get("features"), list)
    ):
        raise InputError("GeoJSON: expected a FeatureCollection with a 'features' list")
    area = scenario.area
    c = area.cell_m
    nx, ny = round(area.size_x_m / c), round(area.size_y_m / c)
    centres = np.stack(
        np.meshgrid((np.arange(nx) + 0.5) * c, (np.arange(ny) + 0.5) * c, indexing="ij"), axis=-1
    )
    flat = centres.reshape(-1, 2)
    heights = np.zeros(nx * ny, dtype=np.float64)
    hprop = scenario.city.geojson_height_property
    stations: list[BaseStation] = []
    for k, feat in enumerate(data["features"]):
        where = f"GeoJSON feature {k}"
        if not isinstance(feat, dict) or not isinstance(feat.get("geometry"), dict):
            raise InputError(f"{where}: not a Feature with a geometry")
        geom, props = feat["geometry"], feat.get("properties") or {}
        gtype = geom.get("type")
        if gtype == "Point" and props.get("kind") == "base_station":
            xy = _finite_ring([geom.get("coordinates")] * 3, where)[0]
            z = props.get("z_m", scenario.stations.height_m)
            if not isinstance(z, (int, float)) or not math.isfinite(z) or z <= 0:
                raise InputError(f"{where}: base station 'z_m' must be a positive number")
            stations.append(BaseStation(len(stations), float(xy[0]), float(xy[1]), float(z)))
            continue
        if gtype not in ("Polygon", "MultiPolygon"):
            raise InputError(
                f"{where}: geometry type {gtype!r} is not a building; allowed: Polygon, MultiPolygon"
            )
        h = props.get(hprop)
        if isinstance(h, bool) or not isinstance(h, (int, float)) or not math.isfinite(h) or h <= 0:
            raise InputError(f"{where}: missing or invalid '{hprop}' property (a positive number of metres)")
        polys = [geom.get("coordinates")] if gtype == "Polygon" else geom.get("coordinates")
        if not isinstance(polys, list) or not polys:
            raise InputError(f"{where}: empty coordinates")
        for poly in polys:
            if not isinstance(poly, list) or not poly:
                raise InputError(f"{where}: a polygon needs at least an outer ring")
            outer = _finite_ring(poly[0], where)
            inside = MplPath(outer).contains_points(flat)
            for hole in poly[1:]:
                inside &= ~MplPath(_finite_ring(hole, where)).contains_points(flat)
            heights[inside] = np.maximum(heights[inside], float(h))
    raster = heights.reshape(nx, ny)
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
    return parse_city_geojson(data, scenario)
