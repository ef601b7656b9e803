"""ExploredMap: interval semantics, changed-cell reports, conflict rule, save/load checks."""

import zipfile

import numpy as np
import pytest

from ecaaf.errors import InputError
from ecaaf.mapping.explored import QUALITY_EDGE, QUALITY_LOCAL, ExploredMap


def test_empty_map_knows_nothing() -> None:
    m = ExploredMap.empty((4, 5), 1.0, prior_max_m=100.0)
    assert m.coverage() == 0 and not m.observed.any()
    assert np.isnan(m.heights_m).all()


def test_exact_observation_and_changed_cells() -> None:
    m = ExploredMap.empty((4, 4), 1.0, 100.0)
    cx, cy = m.observe_exact(np.array([1, 1, 2]), np.array([1, 1, 3]), np.array([10.0, 12.0, 0.0]))
    assert sorted(zip(cx.tolist(), cy.tolist(), strict=True)) == [(1, 1), (2, 3)]
    assert m.heights_m[1, 1] == 12.0  # highest reading wins within one call
    assert m.known.sum() == 2 and m.coverage() == 2 / 16
    cx, _ = m.observe_exact(np.array([1]), np.array([1]), np.array([12.0]))
    assert cx.size == 0  # no change, no report


def test_bounds_shrink_and_hits_win_over_free_space() -> None:
    m = ExploredMap.empty((3, 3), 1.0, 100.0)
    m.observe_upper(np.array([0]), np.array([0]), np.array([30.0]))
    assert m.upper_m[0, 0] == 30 and not m.known[0, 0]
    m.observe_lower(np.array([0]), np.array([0]), np.array([20.0]))
    assert (m.lower_m[0, 0], m.upper_m[0, 0]) == (20, 30)
    m.observe_lower(np.array([0]), np.array([0]), np.array([35.0]))  # contradicts "free at 30": hit wins
    assert (m.lower_m[0, 0], m.upper_m[0, 0]) == (35, 100)  # the wrong free pass is forgotten
    m.observe_upper(np.array([0]), np.array([0]), np.array([10.0]))  # cannot go below a proven hit
    assert m.upper_m[0, 0] == 35


def test_local_quality_never_overwrites_edge() -> None:
    m = ExploredMap.empty((2, 2), 1.0, 100.0)
    m.observe_exact(np.array([0]), np.array([0]), np.array([40.0]), quality=QUALITY_EDGE)
    m.observe_exact(np.array([0]), np.array([0]), np.array([42.0]), quality=QUALITY_LOCAL)
    assert m.heights_m[0, 0] == 40
    m.observe_exact(np.array([0]), np.array([0]), np.array([41.0]), quality=QUALITY_EDGE)
    assert m.heights_m[0, 0] == 41


def test_bad_observations_rejected() -> None:
    m = ExploredMap.empty((2, 2), 1.0, 100.0)
    with pytest.raises(InputError, match="outside"):
        m.observe_exact(np.array([2]), np.array([0]), np.array([1.0]))
    with pytest.raises(InputError, match="finite"):
        m.observe_upper(np.array([0]), np.array([0]), np.array([np.nan]))


def test_save_load_round_trip_and_shape_checks(tmp_path) -> None:
    m = ExploredMap.empty((6, 7), 2.0, 80.0)
    m.observe_exact(np.array([1, 2]), np.array([3, 4]), np.array([5.0, 0.0]))
    m.observe_upper(np.array([5]), np.array([6]), np.array([9.0]))
    p = tmp_path / "m.npz"
    m.save(p)
    back = ExploredMap.load(p, shape=(6, 7), cell_m=2.0)
    assert np.array_equal(back.lower_m, m.lower_m) and np.array_equal(back.upper_m, m.upper_m)
    assert back.prior_max_m == 80.0
    with pytest.raises(InputError, match="shape"):
        ExploredMap.load(p, shape=(7, 7))
    with pytest.raises(InputError, match="cells"):
        ExploredMap.load(p, cell_m=1.0)
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip")
    with pytest.raises(InputError, match="not an ecaaf explored-map"):
        ExploredMap.load(junk)


@pytest.mark.parametrize("kind", ["empty", "truncated", "npy", "corrupt_member", "missing_key"])
def test_load_rejects_damaged_files_with_input_error(tmp_path, kind) -> None:
    """Every damaged file is an InputError naming the file (an empty one raised EOFError, which
    the CLI's click turned into "aborted", exit 130; a truncated one a BadZipFile traceback)."""
    good = tmp_path / "good.npz"
    ExploredMap.empty((6, 7), 2.0, 80.0).save(good)
    data = good.read_bytes()
    bad = tmp_path / f"{kind}.npz"
    if kind == "empty":
        bad.write_bytes(b"")
    elif kind == "truncated":
        bad.write_bytes(data[: len(data) // 2])
    elif kind == "npy":
        np.save(tmp_path / "a.npy", np.zeros(3))
        bad = tmp_path / "a.npy"
    elif kind == "corrupt_member":
        # Flip payload bytes of the first member: the archive's directory is intact, the data not.
        i = 30 + int.from_bytes(data[26:28], "little") + 8  # past the local header and name
        bad.write_bytes(data[:i] + bytes(b ^ 0xFF for b in data[i : i + 16]) + data[i + 16 :])
        assert zipfile.is_zipfile(bad)
    else:
        np.savez(bad, lower_m=np.zeros((6, 7)))
    with pytest.raises(InputError, match=f"{bad.name}: not an ecaaf explored-map"):
        ExploredMap.load(bad)


def test_wall_hit_above_an_exact_height_voids_it() -> None:
    """Noisy onboard poses put ground hits into a building's corner cells ("known ground"); the
    wall hits that followed were ignored and the UAV flew into the building (campaign test 8 /
    Baseline). A hit clearly above an exact height now voids it; one within the pose noise
    (a roof edge seen from a noisy pose) does not."""
    m = ExploredMap.empty((3, 3), 1.0, 100.0)
    m.observe_exact(np.array([0, 1]), np.array([0, 0]), np.array([0.1, 20.0]), quality=QUALITY_LOCAL)
    cx, cy = m.observe_lower(np.array([0, 1]), np.array([0, 0]), np.array([10.0, 20.6]), QUALITY_LOCAL)
    assert list(zip(cx.tolist(), cy.tolist(), strict=True)) == [(0, 0)]
    assert (m.lower_m[0, 0], m.upper_m[0, 0]) == (10.0, 100.0) and not m.known[0, 0]
    assert m.heights_m[1, 0] == 20.0  # within the tolerance: the exact roof stands
    m.observe_exact(np.array([0]), np.array([0]), np.array([69.6]), quality=QUALITY_LOCAL)
    assert m.heights_m[0, 0] == 69.6  # the roof, once seen, is exact again
    m.observe_exact(np.array([2]), np.array([0]), np.array([0.0]), quality=QUALITY_EDGE)
    m.observe_lower(np.array([2]), np.array([0]), np.array([8.0]), QUALITY_LOCAL)
    assert m.heights_m[2, 0] == 0.0  # a noisy onboard hit never voids an exact edge reading
