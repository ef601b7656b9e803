"""Base-station placement: spread, on streets or roofs, explicit positions checked."""

import numpy as np
import pytest

from ecaaf.config import Scenario
from ecaaf.errors import InputError
from ecaaf.world.city import generate_manhattan


def test_default_three_street_stations_spread_and_on_ground() -> None:
    city = generate_manhattan(Scenario())
    assert len(city.stations) == 3
    xy = np.array([[b.x_m, b.y_m] for b in city.stations])
    assert np.all(city.height_at(xy) == 0)
    assert all(b.z_m == 25.0 for b in city.stations)
    d = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
    assert d[np.triu_indices(3, 1)].min() > 150  # spread over the area


def test_rooftop_stations_stand_on_roofs() -> None:
    s = Scenario()
    s.stations.placement = "rooftop"
    city = generate_manhattan(s)
    for b in city.stations:
        roof = float(city.height_at(np.array([b.x_m, b.y_m])))
        assert roof > 0
        assert b.z_m == max(25.0, roof + s.stations.rooftop_mast_m)


def test_explicit_station_inside_building_is_rejected() -> None:
    city = generate_manhattan(Scenario())
    x0, y0, x1, y1, _h = city.boxes[np.argmax(city.boxes[:, 4])]
    s = Scenario()
    s.stations.positions_m = [((x0 + x1) / 2, (y0 + y1) / 2), (1.0, 1.0), (2.0, 2.0)]
    with pytest.raises(InputError, match=r"positions_m\[0\].*inside"):
        generate_manhattan(s)
