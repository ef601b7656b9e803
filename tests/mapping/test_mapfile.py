"""The map file of map reuse: load(save(x)) == x bit for bit, a radio map rebuilt from it equals
the one it was saved from, and every bad file is one InputError naming it."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest

from ecaaf.config import Scenario, scenario_from_dict
from ecaaf.errors import InputError
from ecaaf.mapping.explored import QUALITY_EDGE, QUALITY_LOCAL, ExploredMap
from ecaaf.mapping.mapfile import FORMAT_VERSION, MapState, city_digest, csi_bin_count
from ecaaf.mapping.radiomap import RadioMap
from ecaaf.world import build_city
from ecaaf.world.city import City


def _scenario(seed: int = 3, size_m: float = 120.0) -> Scenario:
    return scenario_from_dict({"seed": seed, "area": {"size_x_m": size_m, "size_y_m": size_m}})


def _bins(s: Scenario) -> tuple[float, float]:
    return (s.radiomap.nlos_azimuth_bin_deg, s.radiomap.nlos_elevation_bin_deg)


def _observed_map(city: City, rng: np.random.Generator) -> ExploredMap:
    """An explored map with evidence of every kind: exact heights of two qualities, wall hits
    and free-space passes, all consistent with the true city."""
    e = ExploredMap.empty(city.shape, city.cell_m, prior_max_m=150.0)
    nx, ny = city.shape
    n = nx * ny // 3
    ix, iy = rng.integers(0, nx, n), rng.integers(0, ny, n)
    h = city.heights_m[ix, iy]
    e.observe_exact(ix[: n // 2], iy[: n // 2], h[: n // 2], QUALITY_EDGE)
    e.observe_exact(
        ix[n // 2 : n // 2 + 50], iy[n // 2 : n // 2 + 50], h[n // 2 : n // 2 + 50], QUALITY_LOCAL
    )
    walls = h > 0
    e.observe_lower(ix[walls], iy[walls], h[walls] * rng.uniform(0.2, 1.0, int(walls.sum())))
    e.observe_upper(ix, iy, h + rng.uniform(0.5, 30.0, n))
    return e


@pytest.fixture(scope="module")
def city_and_scenario() -> tuple[City, Scenario]:
    s = _scenario()
    return build_city(s), s


def test_load_of_save_is_the_same_state_bit_for_bit(tmp_path: Path, city_and_scenario) -> None:
    city, s = city_and_scenario
    rng = np.random.default_rng(7)
    explored = _observed_map(city, rng)
    bins = rng.random((len(city.stations), csi_bin_count(*_bins(s)))) < 0.05
    state = MapState.of("ecaaf", city, explored, _bins(s), bins)
    state.save(tmp_path / "m.npz")
    back = MapState.load(tmp_path / "m.npz")
    assert back == state
    for a, b in ((back.explored.lower_m, explored.lower_m), (back.explored.upper_m, explored.upper_m)):
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes()
    assert back.explored.quality.dtype == np.int8 and np.array_equal(back.explored.quality, explored.quality)
    assert back.city_sha256 == city_digest(city) and back.strategy == "ecaaf"
    back.check_city(city)  # made in this city: accepted
    # equality sees a change of one cell's bound, and of one CSI bin
    other = MapState.load(tmp_path / "m.npz")
    other.explored.upper_m[0, 0] = np.nextafter(other.explored.upper_m[0, 0], 0.0)
    assert other != state
    flipped = MapState.of(
        "ecaaf", city, explored, _bins(s), bins ^ (np.arange(bins.size) == 3).reshape(bins.shape)
    )
    assert flipped != state


def test_a_radio_map_rebuilt_from_the_file_equals_the_saved_one(tmp_path: Path, city_and_scenario) -> None:
    """The file holds no radio-map table: a mission rebuilds them from the explored map and the
    CSI bins; that must equal the map that learnt them incrementally, bit for bit."""
    city, s = city_and_scenario
    rng = np.random.default_rng(11)
    explored = ExploredMap.empty(city.shape, city.cell_m, prior_max_m=150.0)
    rm = RadioMap.build(explored, city.stations, s, active=[0])
    rm.query_table(0, np.array([[60.0, 60.0, 30.0]]))  # part of the lazy build done first
    grown = _observed_map(city, rng)
    changed = np.nonzero((grown.lower_m != explored.lower_m) | (grown.upper_m != explored.upper_m))
    explored = grown
    rm.update(explored, *changed)
    uav = np.column_stack([rng.uniform(0, 120, 40), rng.uniform(0, 120, 40), rng.uniform(10, 50, 40)])
    corr = rm.apply_csi(0, uav, rng.random(40) < 0.5)
    assert corr.bins_marked > 0  # the test exercises the CSI corrections
    MapState.of("ecaaf", city, explored, _bins(s), rm.sticky_nlos).save(tmp_path / "m.npz")
    back = MapState.load(tmp_path / "m.npz")
    rebuilt = RadioMap.build(back.explored, city.stations, s, active=[0])
    assert rebuilt.restore_nlos_bins(0, back.csi_nlos_bins[0]) == corr.bins_marked
    for name in ("map_state", "state", "gain_db", "capacity_bps", "z_lower_m", "z_upper_m"):
        a, b = getattr(rebuilt, name)[0], getattr(rm, name)[0]
        assert a.tobytes() == b.tobytes(), name
    assert np.array_equal(rebuilt.sticky_nlos, rm.sticky_nlos)


def test_another_city_is_refused_in_one_line(city_and_scenario) -> None:
    city, s = city_and_scenario
    state = MapState.of("baseline", city, ExploredMap.empty(city.shape, city.cell_m, 150.0), _bins(s))
    bigger = build_city(_scenario(size_m=160.0))
    with pytest.raises(
        InputError, match=r"another city: a 120 x 120 grid of 1 m cells .* this city is 160 x 160"
    ):
        state.check_city(bigger)
    same_size = build_city(_scenario(seed=4))
    with pytest.raises(InputError, match="another city of the same size"):
        state.check_city(same_size)
    coarse = scenario_from_dict({"seed": 3, "area": {"size_x_m": 120.0, "size_y_m": 120.0, "cell_m": 2.0}})
    with pytest.raises(InputError, match="this city is 60 x 60 of 2 m"):
        state.check_city(build_city(coarse))


def _rewrite(src: Path, dst: Path, **changes: object) -> None:
    with np.load(src) as z:
        arrays = {k: z[k] for k in z.files}
    arrays.update(changes)  # type: ignore[arg-type]
    arrays = {k: v for k, v in arrays.items() if v is not None}
    np.savez_compressed(dst, **arrays)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("case", "message"),
    [
        ("missing", "map file not found"),
        ("text", "not a complete .npz archive"),
        ("truncated", "not a complete .npz archive"),
        ("corrupt", "not an ecaaf map file"),
        ("version", f"format version {FORMAT_VERSION + 1}, this ecaaf reads version {FORMAT_VERSION}"),
        ("format", "not an ecaaf map file \\(format 'ecaaf-radiomap'\\)"),
        ("no_array", "no array 'csi_nlos_bins'"),
        ("bins", "csi_nlos_bins has shape"),
        ("bounds", "0 <= lower_m <= upper_m"),
        ("grid", "city_shape \\(121, 120\\) does not match"),
        ("explored_map", "not an ecaaf map file \\(no array 'format'\\)"),
    ],
)
def test_bad_files_are_one_input_error_naming_the_file(
    tmp_path: Path, city_and_scenario, case: str, message: str
) -> None:
    city, s = city_and_scenario
    good = tmp_path / "good.npz"
    MapState.of("ecaaf", city, _observed_map(city, np.random.default_rng(1)), _bins(s)).save(good)
    bad = tmp_path / "bad.npz"
    data = good.read_bytes()
    if case == "text":
        bad.write_text("lower_m,upper_m\n1,2\n")
    elif case == "truncated":
        bad.write_bytes(data[: len(data) // 2])
    elif case == "corrupt":  # flip bytes inside the largest member's compressed data
        with zipfile.ZipFile(good) as zf:
            info = max(zf.infolist(), key=lambda i: i.compress_size)
        start = info.header_offset + 30 + len(info.filename) + len(info.extra) + info.compress_size // 2
        bad.write_bytes(data[:start] + bytes(b ^ 0xFF for b in data[start : start + 64]) + data[start + 64 :])
    elif case == "version":
        _rewrite(good, bad, format_version=np.int64(FORMAT_VERSION + 1))
    elif case == "format":
        _rewrite(good, bad, format=np.array("ecaaf-radiomap"))
    elif case == "no_array":
        _rewrite(good, bad, csi_nlos_bins=None)
    elif case == "bins":
        _rewrite(good, bad, csi_nlos_bins=np.zeros((len(city.stations), 3), dtype=bool))
    elif case == "bounds":
        with np.load(good) as z:
            lower = z["lower_m"].copy()
        lower[5, 5] = 1e3
        _rewrite(good, bad, lower_m=lower)
    elif case == "grid":
        _rewrite(good, bad, city_shape=np.array([121, 120]))
    elif case == "explored_map":  # an explored map alone (ExploredMap.save) is not a map file
        ExploredMap.empty(city.shape, city.cell_m, 150.0).save(bad)
    path = tmp_path / "nowhere.npz" if case == "missing" else bad
    with pytest.raises(InputError, match=message) as err:
        MapState.load(path)
    text = str(err.value)
    assert "\n" not in text and str(path) in text
