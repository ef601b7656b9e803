"""Property-based fuzz of the three loaders of user files: a scenario TOML, a city GeoJSON and an
explored-map archive. Whatever the input, each gives a valid object or one ``EcaafError``
(``ConfigError``/``InputError``: the CLI's one line and exit 2), never another exception."""

from __future__ import annotations

import io
import math
import tempfile
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import tomli_w
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from ecaaf.config import Scenario, load_scenario
from ecaaf.config.resources import estimate_mission_memory
from ecaaf.errors import EcaafError, InputError
from ecaaf.mapping.explored import ExploredMap
from ecaaf.world.city import City
from ecaaf.world.geojson import parse_city_geojson, read_city_geojson

FUZZ = settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])

scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
)
json_values = st.recursive(
    scalars,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=4),
    max_leaves=20,
)


def _leaf_fields(model: Any, prefix: tuple[str, ...] = ()) -> list[tuple[str, ...]]:
    out = []
    for name, info in model.model_fields.items():
        ann = info.annotation
        if isinstance(ann, type) and hasattr(ann, "model_fields"):
            out += _leaf_fields(ann, (*prefix, name))
        else:
            out.append((*prefix, name))
    return out


FIELDS = _leaf_fields(Scenario)
toml_scalars = st.one_of(
    st.booleans(),
    st.integers(min_value=-(2**63), max_value=2**63 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
)
toml_values = st.recursive(toml_scalars, lambda inner: st.lists(inner, max_size=3), max_leaves=8)


def _load_text(text: str) -> Scenario | None:
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "s.toml"
        p.write_text(text, encoding="utf-8")
        try:
            return load_scenario(p)
        except EcaafError:
            return None


@FUZZ
@given(st.lists(st.tuples(st.sampled_from(FIELDS), toml_values), max_size=6))
def test_scenario_toml_with_any_values_is_valid_or_one_error(assignments: list[Any]) -> None:
    """Real field names with values of any type: bools where numbers go, strings, NaN, nested
    lists. A scenario that loads must be usable: its memory estimate is computable."""
    doc: dict[str, Any] = {}
    for path, value in assignments:
        d = doc
        for part in path[:-1]:
            d = d.setdefault(part, {})
            if not isinstance(d, dict):
                break
        else:
            d[path[-1]] = value
    scenario = _load_text(tomli_w.dumps(doc))
    if scenario is not None:
        assert estimate_mission_memory(scenario).total_bytes > 0


@FUZZ
@given(st.text(alphabet=st.sampled_from(list("[]{}=\".,ab1 \n#'-")), max_size=120))
def test_scenario_toml_from_any_text_is_valid_or_one_error(text: str) -> None:
    _load_text(text)


def test_deeply_nested_toml_is_one_error(tmp_path: Path) -> None:
    p = tmp_path / "deep.toml"
    p.write_text("a = " + "[" * 100_000 + "]" * 100_000 + "\n")
    with pytest.raises(EcaafError, match="nested too deeply"):
        load_scenario(p)


SMALL = Scenario.model_validate(
    {"area": {"size_x_m": 40.0, "size_y_m": 40.0, "cell_m": 2.0}, "stations": {"count": 1}}
)
coordinate = st.one_of(
    st.floats(min_value=-60, max_value=100, allow_nan=False),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-5, max_value=60),
    st.booleans(),
    st.text(max_size=2),
    st.none(),
)
position = st.one_of(st.lists(coordinate, min_size=0, max_size=3), coordinate)
ring = st.lists(position, min_size=0, max_size=7)
geometry = st.fixed_dictionaries(
    {
        "type": st.sampled_from(["Polygon", "MultiPolygon", "Point", "LineString", 3]),
        "coordinates": st.one_of(
            st.lists(ring, max_size=3),
            st.lists(st.lists(ring, max_size=2), max_size=2),
            position,
            json_values,
        ),
    }
)
properties = st.one_of(
    st.fixed_dictionaries(
        {"height": st.one_of(st.floats(min_value=-10, max_value=300), coordinate)},
        optional={"kind": st.sampled_from(["base_station", "building", 1]), "z_m": coordinate},
    ),
    json_values,
)
feature = st.one_of(
    st.fixed_dictionaries({"type": st.just("Feature"), "geometry": geometry, "properties": properties}),
    json_values,
)
collection = st.one_of(
    st.fixed_dictionaries({"type": st.just("FeatureCollection"), "features": st.lists(feature, max_size=5)}),
    json_values,
)


@FUZZ
@given(collection)
def test_geojson_of_any_shape_is_a_city_or_one_input_error(data: Any) -> None:
    try:
        city = parse_city_geojson(data, SMALL)
    except InputError:
        return
    assert isinstance(city, City) and city.heights_m.shape == (20, 20)
    assert np.all(np.isfinite(city.heights_m)) and city.heights_m.min() >= 0
    assert city.heights_m.max() <= SMALL.city.height_max_m and len(city.stations) >= 1


@FUZZ
@given(st.binary(max_size=200) | st.text(max_size=200).map(str.encode))
def test_geojson_file_of_any_bytes_is_one_input_error(raw: bytes) -> None:
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "c.geojson"
        p.write_bytes(raw)
        try:
            read_city_geojson(p, SMALL)
        except InputError:
            pass


def test_deeply_nested_geojson_is_one_input_error(tmp_path: Path) -> None:
    p = tmp_path / "deep.geojson"
    p.write_text('{"type": "FeatureCollection", "features": ' + "[" * 100_000 + "]" * 100_000 + "}")
    with pytest.raises(InputError, match="nested too deeply"):
        read_city_geojson(p, SMALL)


array_shapes = st.lists(st.integers(min_value=0, max_value=5), min_size=0, max_size=3).map(tuple)
dtypes = st.sampled_from(["<f8", "<f4", "|i1", "<i8", "|b1", "<c16", "<U3", "|u1"])


@st.composite
def arrays(draw: Any) -> np.ndarray:
    shape, dtype = draw(array_shapes), np.dtype(draw(dtypes))
    n = int(np.prod(shape))
    if dtype.kind in "fc":
        values = draw(
            st.lists(st.floats(allow_nan=True, allow_infinity=True, width=32), min_size=n, max_size=n)
        )
    elif dtype.kind == "U":
        values = draw(st.lists(st.text(max_size=3), min_size=n, max_size=n))
    elif dtype.kind == "b":
        values = draw(st.lists(st.booleans(), min_size=n, max_size=n))
    else:
        info = np.iinfo(dtype)
        values = draw(st.lists(st.integers(int(info.min), int(info.max)), min_size=n, max_size=n))
    return np.array(values, dtype=dtype).reshape(shape)


KEYS = ["lower_m", "upper_m", "quality", "cell_m", "prior_max_m", "other"]


def _load_bytes(raw: bytes, shape: tuple[int, int] | None) -> None:
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "e.npz"
        p.write_bytes(raw)
        try:
            m = ExploredMap.load(p, shape)
        except InputError:
            return
        assert m.lower_m.shape == m.upper_m.shape == m.quality.shape and m.lower_m.ndim == 2
        assert np.all(np.isfinite(m.lower_m)) and np.all(m.lower_m >= 0) and np.all(m.lower_m <= m.upper_m)
        assert math.isfinite(m.cell_m) and m.cell_m > 0 and m.quality.dtype == np.int8
        if shape is not None:
            assert m.lower_m.shape == shape


@FUZZ
@given(
    st.dictionaries(st.sampled_from(KEYS), arrays(), max_size=6),
    st.booleans(),
    st.sampled_from([None, (2, 3)]),
)
def test_explored_map_archive_of_any_arrays_is_a_map_or_one_input_error(
    content: dict[str, np.ndarray], compress: bool, shape: tuple[int, int] | None
) -> None:
    buf = io.BytesIO()
    (np.savez_compressed if compress else np.savez)(buf, **content)
    _load_bytes(buf.getvalue(), shape)


def _valid_archive() -> bytes:
    buf = io.BytesIO()
    m = ExploredMap.empty((2, 3), 2.0, 80.0)
    np.savez_compressed(
        buf,
        lower_m=m.lower_m,
        upper_m=m.upper_m,
        quality=m.quality,
        cell_m=np.float64(2.0),
        prior_max_m=np.float64(80.0),
    )
    return buf.getvalue()


VALID = _valid_archive()


@FUZZ
@given(st.lists(st.tuples(st.integers(0, len(VALID) - 1), st.integers(0, 255)), min_size=1, max_size=6))
def test_explored_map_archive_with_damaged_bytes_is_a_map_or_one_input_error(
    flips: list[tuple[int, int]],
) -> None:
    raw = bytearray(VALID)
    for at, value in flips:
        raw[at] = value
    _load_bytes(bytes(raw), None)


@FUZZ
@given(st.integers(0, len(VALID)))
def test_explored_map_archive_cut_anywhere_is_one_input_error(n: int) -> None:
    assume(n < len(VALID))
    _load_bytes(VALID[:n], (2, 3))


def test_an_archive_declaring_huge_arrays_is_refused_before_inflating(tmp_path: Path) -> None:
    """A 1 KB file whose headers declare 447 GiB: refused from the headers, with the size."""
    p = tmp_path / "huge.npz"
    with zipfile.ZipFile(p, "w") as zf:
        for name, shape, dtype in (
            ("lower_m", (200_000, 300_000), "<f8"),
            ("upper_m", (200_000, 300_000), "<f8"),
            ("quality", (200_000, 300_000), "|i1"),
            ("cell_m", (), "<f8"),
            ("prior_max_m", (), "<f8"),
        ):
            with zf.open(f"{name}.npy", "w") as fh:
                np.lib.format.write_array_header_1_0(
                    fh, {"descr": dtype, "fortran_order": False, "shape": shape}
                )
    cells = 200_000 * 300_000
    need_gib = (cells * (8 + 8 + 1) + 16 + cells * 17) / 2**30  # the arrays, then their conversions
    with pytest.raises(InputError, match=rf"would need about {need_gib:.1f} GiB of memory"):
        ExploredMap.load(p)
    with pytest.raises(InputError, match=r"shape \(200000, 300000\), the city grid is \(400, 400\)"):
        ExploredMap.load(p, (400, 400))
