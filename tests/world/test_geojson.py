"""GeoJSON import/export: exact round trip, clear errors for malformed input."""

import json

import numpy as np
import pytest

from ecaaf.config import Scenario
from ecaaf.errors import InputError
from ecaaf.world.city import generate_manhattan
from ecaaf.world.geojson import city_to_geojson, parse_city_geojson, read_city_geojson, write_city_geojson


def test_round_trip_is_exact(tmp_path) -> None:
    s = Scenario(seed=4)
    city = generate_manhattan(s)
    path = tmp_path / "c.geojson"
    write_city_geojson(city, path)
    back = read_city_geojson(path, s)
    assert np.array_equal(back.heights_m, city.heights_m)
    assert back.stations == city.stations


def test_polygon_with_hole_and_multipolygon_rasterise_by_cell_centre() -> None:
    s = Scenario()
    s.area.size_x_m = s.area.size_y_m = 20.0
    square = [[2, 2], [12, 2], [12, 12], [2, 12], [2, 2]]
    hole = [[5, 5], [9, 5], [9, 9], [5, 9], [5, 5]]
    other = [[[[14, 14], [18, 14], [18, 18], [14, 18], [14, 14]]]]
    data = {
        "type": "FeatureCollection",
        "features": [
            {
                "type": "Feature",
                "geometry": {"type": "Polygon", "coordinates": [square, hole]},
                "properties": {"height": 30},
            },
            {
                "type": "Feature",
                "geometry": {"type": "MultiPolygon", "coordinates": other},
                "properties": {"height": 12.5},
            },
        ],
    }
    city = parse_city_geojson(data, s)
    assert city.heights_m[3, 3] == 30 and city.heights_m[6, 6] == 0 and city.heights_m[15, 15] == 12.5
    assert np.sum(city.heights_m == 30) == 100 - 16 and np.sum(city.heights_m == 12.5) == 16


def _fc(geom, props):
    return {
        "type": "FeatureCollection",
        "features": [{"type": "Feature", "geometry": geom, "properties": props}],
    }


SQUARE = [[[10, 10], [20, 10], [20, 20], [10, 20], [10, 10]]]


@pytest.mark.parametrize(
    ("data", "match"),
    [
        (_fc({"type": "Polygon", "coordinates": SQUARE}, {}), "feature 0: missing or invalid 'height'"),
        (_fc({"type": "Polygon", "coordinates": SQUARE}, {"height": "tall"}), "invalid 'height'"),
        (
            _fc({"type": "LineString", "coordinates": [[0, 0], [1, 1]]}, {"height": 3}),
            "allowed: Polygon, MultiPolygon",
        ),
        (
            _fc(
                {"type": "Polygon", "coordinates": [[[10, 10], [float("nan"), 10], [20, 20], [10, 10]]]},
                {"height": 3},
            ),
            "NaN",
        ),
        ({"type": "Feature"}, "expected a FeatureCollection"),
    ],
)
def test_malformed_geojson_is_one_clear_line(data, match) -> None:
    with pytest.raises(InputError, match=match) as exc:
        parse_city_geojson(data, Scenario())
    assert "\n" not in str(exc.value)


def test_exported_document_is_valid_json_with_heights() -> None:
    doc = city_to_geojson(generate_manhattan(Scenario()))
    text = json.dumps(doc, allow_nan=False)
    assert "base_station" in text
    buildings = [f for f in doc["features"] if f["properties"]["kind"] == "building"]
    assert all(f["properties"]["height"] > 0 for f in buildings)
