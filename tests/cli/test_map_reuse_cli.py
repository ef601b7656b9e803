"""``ecaaf case-study --save-maps`` / ``--map``: the second flight from the first's maps, and
every bad map (another city, a truncated or corrupt file, another format version) is one line on
stderr and exit code 2."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ecaaf.cli import main
from ecaaf.config import scenario_from_dict
from ecaaf.mapping.explored import ExploredMap
from ecaaf.mapping.mapfile import FORMAT_VERSION, MapState
from ecaaf.world import build_city

# tests/sim/test_map_reuse.py's scenario (2 Mbit frames: the uplink bounds the speed)
SMALL = """
seed = 1
[area]
size_x_m = 200.0
size_y_m = 200.0
[mission]
start_dest_distance_m = 110.0
time_limit_s = 90.0
[vision]
frame_bits = 2.0e6
"""


def _one_error_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert "Traceback" not in err, err
    errors = [ln for ln in lines if ln.startswith("error: ")]
    assert len(errors) == 1 and lines[-1] == errors[0], err
    return errors[0]


@pytest.fixture(scope="module")
def small_config(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("cfg") / "small.toml"
    p.write_text(SMALL)
    return p


def _empty_map(seed: int, size_m: float, path: Path) -> Path:
    s = scenario_from_dict({"seed": seed, "area": {"size_x_m": size_m, "size_y_m": size_m}})
    city = build_city(s)
    bins = (s.radiomap.nlos_azimuth_bin_deg, s.radiomap.nlos_elevation_bin_deg)
    MapState.of("ecaaf", city, ExploredMap.empty(city.shape, city.cell_m, 150.0), bins).save(path)
    return path


def test_a_second_case_study_from_the_first_ones_maps(small_config: Path, tmp_path: Path) -> None:
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["case-study", "--config", str(small_config), "--out", str(a), "--save-maps"]) == 0
    assert main(["case-study", "--config", str(small_config), "--out", str(b), "--map", str(a)]) == 0
    first, second = (json.loads((d / "metrics.json").read_text()) for d in (a, b))
    for name in ("baseline", "ecaaf", "globemap"):
        assert (a / f"map_{name}.npz").is_file() and not (b / f"map_{name}.npz").exists()
        f1, f2 = first["map_reuse"][name], second["map_reuse"][name]
        assert f1["prior_map"] is None and f2["prior_map"] == name
        assert f2["frames"]["edge"] + f2["frames"]["local"] < f1["frames"]["edge"] + f1["frames"]["local"]
        t1 = first["strategies"][name]["metrics"]["duration_s"]
        t2 = second["strategies"][name]["metrics"]["duration_s"]
        assert t2 < t1, name
        assert second["strategies"][name]["metrics"]["collisions"] == 0
    # one map file for every strategy: all start from ECAAF's
    c = tmp_path / "c"
    assert (
        main(
            ["case-study", "--config", str(small_config), "--out", str(c), "--map", str(a / "map_ecaaf.npz")]
        )
        == 0
    )
    doc = json.loads((c / "metrics.json").read_text())
    assert {v["prior_map"] for v in doc["map_reuse"].values()} == {"ecaaf"}


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda d: _empty_map(1, 120.0, d / "m.npz"), "of another city: a 120 x 120 grid of 1 m cells"),
        (lambda d: _empty_map(2, 200.0, d / "m.npz"), "of another city of the same size"),
    ],
)
def test_a_map_of_another_city_is_one_line_exit_2(
    make, message: str, small_config: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = make(tmp_path)
    rc = main(["case-study", "--config", str(small_config), "--out", str(tmp_path / "o"), "--map", str(path)])
    line = _one_error_line(capsys.readouterr().err)
    assert rc == 2 and message in line
    assert not (tmp_path / "o" / "metrics.json").exists()


@pytest.mark.parametrize("case", ["truncated", "version", "missing_in_dir"])
def test_a_bad_map_file_is_one_line_exit_2_before_any_work(
    case: str,
    small_config: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    good = _empty_map(1, 200.0, tmp_path / "good.npz")
    arg = tmp_path / "bad.npz"
    if case == "truncated":
        data = good.read_bytes()
        arg.write_bytes(data[: len(data) - 100])
        want = "not a complete .npz archive"
    elif case == "version":
        with np.load(good) as z:
            arrays = {k: z[k] for k in z.files}
        arrays["format_version"] = np.int64(FORMAT_VERSION + 1)
        np.savez_compressed(arg, **arrays)  # type: ignore[arg-type]
        want = f"format version {FORMAT_VERSION + 1}"
    else:
        arg = tmp_path / "maps"
        arg.mkdir()
        want = "map file not found"

    def no_work(*args: object, **kwargs: object) -> None:
        raise AssertionError("work started before the map was checked")

    import ecaaf.experiments.case_study as case_study

    monkeypatch.setattr(case_study, "run_case_study", no_work)
    rc = main(["case-study", "--config", str(small_config), "--out", str(tmp_path / "o"), "--map", str(arg)])
    line = _one_error_line(capsys.readouterr().err)
    assert rc == 2 and want in line and str(arg) in line
