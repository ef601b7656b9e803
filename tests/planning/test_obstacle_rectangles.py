"""The compiled rectangle cover (heights within a spread) equals a plain row-merging reference
(as sets), and each rectangle's height is the highest cell it covers; the closing before it
leaves the inflated raster unchanged."""

from __future__ import annotations

import numpy as np
import pytest

from ecaaf.planning.belief import changed_box, inflated_heights_m, margin_cells, refreshed_locally
from ecaaf.planning.obstacles import (
    _band_rectangles,
    building_boxes,
    closed_window,
    face_distance_m,
    interleaved_nearest_boxes,
    nearest_boxes,
)


def _reference(
    mask: np.ndarray, height: np.ndarray, wall_m: float, spread_m: float
) -> set[tuple[int, int, int, int]]:
    """Runs grown greedily along j while their heights spread over at most ``spread_m`` (walls
    only with walls), merged across i while the run's extent stays identical and the merged
    spread stays within ``spread_m`` (plain Python)."""

    def fits(cells: list[float]) -> bool:
        walls = [h >= wall_m for h in cells]
        return all(walls) or (not any(walls) and max(cells) - min(cells) <= spread_m)

    done: set[tuple[int, int, int, int]] = set()
    open_: dict[tuple[int, int], tuple[int, list[float]]] = {}
    for i in range(mask.shape[0] + 1):
        runs: dict[tuple[int, int], list[float]] = {}
        if i < mask.shape[0]:
            j = 0
            while j < mask.shape[1]:
                if mask[i, j]:
                    a, cells = j, [float(height[i, j])]
                    while (
                        j + 1 < mask.shape[1] and mask[i, j + 1] and fits([*cells, float(height[i, j + 1])])
                    ):
                        j += 1
                        cells.append(float(height[i, j]))
                    runs[(a, j + 1)] = cells
                j += 1
        still: dict[tuple[int, int], tuple[int, list[float]]] = {}
        for ext, (i0, cells) in open_.items():
            if ext in runs and fits(cells + runs[ext]):
                still[ext] = (i0, cells + runs.pop(ext))
            else:
                done.add((i0, i, ext[0], ext[1]))
        for ext, cells in runs.items():
            still[ext] = (i, cells)
        open_ = still
    return done


@pytest.mark.parametrize("seed", range(6))
def test_band_rectangles_equal_the_reference(seed: int) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(40):
        n, m = (int(v) for v in rng.integers(1, 30, 2))
        mask = rng.random((n, m)) < rng.uniform(0.2, 0.95)
        height = rng.choice([rng.uniform(0.0, 20.0, (n, m)), rng.uniform(10.0, 60.0, (n, m))], axis=0)
        height = np.where(rng.random((n, m)) < 0.2, 150.0, height)
        spread = float(rng.choice([0.0, 2.0, 5.0, 100.0]))
        rects, tops = _band_rectangles(mask, height, 47.0, spread)
        got = {tuple(int(v) for v in r) for r in rects}
        assert got == _reference(mask, height, 47.0, spread)
        assert len(got) == rects.shape[0]
        for (i0, i1, j0, j1), h in zip(rects, tops, strict=True):
            assert h == height[i0:i1, j0:j1].max()


def test_building_boxes_of_a_two_band_block() -> None:
    """A 4 x 3 block, top row 30 m, the rest 12 m, with 5 m bands: two boxes, hand-computed."""
    lower = np.zeros((8, 8))
    lower[2:6, 3:6] = 12.0
    lower[5, 3:6] = 30.0
    boxes = building_boxes(lower, 2.0, min_height_m=1.0)
    assert sorted(map(tuple, boxes.tolist())) == [(4.0, 6.0, 10.0, 12.0, 12.0), (10.0, 6.0, 12.0, 12.0, 30.0)]


def test_a_wall_with_heights_either_side_of_a_band_edge_is_one_box() -> None:
    """Wall hits at 14.8 and 15.6 m alternate cell by cell: fixed 5 m bands cut it into 1 m
    slivers (the MPC's 8 nearest boxes were then all pieces of one wall); the spread does not."""
    lower = np.zeros((30, 10))
    lower[2:28, 4] = np.where(np.arange(26) % 2 == 0, 14.8, 15.6)
    boxes = building_boxes(lower, 1.0, min_height_m=1.0)
    assert boxes.tolist() == [[2.0, 4.0, 28.0, 5.0, 15.6]]


@pytest.mark.parametrize("seed", range(4))
def test_closing_leaves_the_inflated_raster_unchanged(seed: int) -> None:
    """``δ(ε(δ(f))) = δ(f)``: the gate's inflated raster of the closed raster is the inflated
    raster itself, so the boxes may be cut from the closed one; a window's closing equals the
    whole raster's closing cropped; closing never lowers a cell."""
    rng = np.random.default_rng(seed)
    lower = np.where(rng.random((70, 50)) < 0.3, rng.uniform(0.0, 60.0, (70, 50)), 0.0)
    lower[10:40, 20] = 150.0
    lower[11:39:3, 20] = 0.0  # a wall seen with gaps
    margin, cell = 3.0, 1.0
    r = margin_cells(margin, cell)
    whole = closed_window(lower, (0, 70, 0, 50), r)
    assert np.all(whole >= lower)
    assert np.all(whole[10:40, 20] == 150.0)  # the gaps are filled
    assert np.array_equal(inflated_heights_m(whole, cell, margin), inflated_heights_m(lower, cell, margin))
    for win in [(5, 33, 7, 41), (0, 20, 30, 50), (50, 70, 0, 12)]:
        part = closed_window(lower, win, r)
        assert np.array_equal(part, whole[win[0] : win[1], win[2] : win[3]])


@pytest.mark.parametrize("seed", range(6))
def test_kept_closing_refreshed_locally_equals_a_window_closing(seed: int) -> None:
    """The planner's whole-map closing, refreshed where the map changed, equals every window's
    own closing (near the raster's edges too) after each of a series of local changes, and
    the locally refreshed inflated raster equals a fresh dilation."""
    from ecaaf.planning.belief import reinflated_heights_m
    from ecaaf.planning.obstacles import closed_heights_m

    rng = np.random.default_rng(50 + seed)
    nx, ny = int(rng.integers(30, 90)), int(rng.integers(30, 90))
    lower = np.where(rng.random((nx, ny)) < 0.2, rng.uniform(0.0, 60.0, (nx, ny)), 0.0)
    margin, cell = float(rng.choice([1.0, 2.0, 3.0])), 1.0
    r = margin_cells(margin, cell)
    closed = closed_heights_m(lower, r)
    infl = inflated_heights_m(lower, cell, margin)
    for _ in range(12):
        before = lower.copy()
        i, j = int(rng.integers(0, nx)), int(rng.integers(0, ny))
        w, d = int(rng.integers(1, 15)), int(rng.integers(1, 15))
        lower[i : i + w, j : j + d] = np.where(rng.random((w, d))[: nx - i, : ny - j] < 0.5, 40.0, 0.0)
        box = changed_box(before, lower)
        again = refreshed_locally(closed, before, lower, 2 * r, lambda a: closed_heights_m(a, r), box)
        closed = refreshed_locally(closed, before, lower, 2 * r, lambda a: closed_heights_m(a, r))
        assert np.array_equal(again, closed)
        assert (
            box is None
            or (lower != before)[box[0] : box[1], box[2] : box[3]].sum() == (lower != before).sum()
        )
        infl = reinflated_heights_m(infl, before, lower, cell, margin)
        assert np.array_equal(closed, closed_heights_m(lower, r))
        assert np.array_equal(infl, inflated_heights_m(lower, cell, margin))
        for _ in range(4):
            i0, j0 = int(rng.integers(0, nx - 1)), int(rng.integers(0, ny - 1))
            win = (i0, int(rng.integers(i0 + 1, nx + 1)), j0, int(rng.integers(j0 + 1, ny + 1)))
            assert np.array_equal(closed[win[0] : win[1], win[2] : win[3]], closed_window(lower, win, r))


def test_face_retry_boxes_cover_both_walls_of_a_street() -> None:
    """A street between two walls cut into 1 m slivers (the ECAAF case study at t = 22 s): the 8
    boxes nearest the warm start are all east slivers, the 8 nearest the rejected plan all west
    ones; the retry's selection takes the nearest of each in turn."""
    east = np.array(
        [[294.0 + 0.3 * i, 120.0 + 3 * i, 295.0 + 0.3 * i, 158.0 - 2 * i, 150.0] for i in range(10)]
    )
    west = np.array([[279.0 - 0.3 * i, 122.0 + 2 * i, 280.0 - 0.3 * i, 141.0 + i, 150.0] for i in range(10)])
    boxes = np.vstack([west, east])
    warm = np.column_stack([np.full(12, 292.0), np.linspace(126.0, 180.0, 12), np.full(12, 26.0)])
    rejected = warm.copy()
    rejected[:, 0] = 283.0
    first = nearest_boxes(boxes, warm, 8)
    assert np.all(first[:, 0] >= 294.0)  # east only: the selection that let the plan hit the west
    assert np.all(nearest_boxes(boxes, rejected, 8)[:, 0] <= 280.0)  # west only
    got = interleaved_nearest_boxes(boxes, first, rejected, 8)
    assert got.shape == (8, 5)
    assert len({b.tobytes() for b in got}) == 8  # no repeats
    assert np.array_equal(got[0], first[0])
    assert (got[:, 0] >= 294.0).sum() == 4 and (got[:, 0] <= 280.0).sum() == 4
    # The nearest box to either path is in the selection.
    for path in (warm, rejected):
        d = face_distance_m(boxes, path).min(axis=1)
        assert any(np.array_equal(boxes[np.argmin(d)], b) for b in got)
    # Shared boxes are taken once, and fewer boxes than the budget are all returned.
    same = interleaved_nearest_boxes(boxes, first, warm, 8)
    assert np.array_equal(np.sort(same, axis=0), np.sort(first, axis=0))
    assert interleaved_nearest_boxes(boxes[:5], boxes[:5], rejected, 8).shape == (5, 5)


def test_label_stats_equal_numpy_ufunc_at() -> None:
    """The one-pass per-component statistics equal bincount / maximum.at / minimum.at (NaN too)."""
    from scipy import ndimage

    from ecaaf.planning.obstacles import _label_stats

    rng = np.random.default_rng(0)
    for trial in range(30):
        a = np.where(rng.random((60, 70)) < 0.5, rng.uniform(0.0, 60.0, (60, 70)), 0.0)
        if trial % 10 == 0:
            a[3, 4] = np.nan
        labels, n = ndimage.label(a > 0)
        flat, wall = labels.ravel(), (a >= 40.0).ravel()
        top, low = np.zeros(n + 1), np.full(n + 1, np.inf)
        with np.errstate(invalid="ignore"):
            np.maximum.at(top, flat, a.ravel())
            np.minimum.at(low, flat, a.ravel())
        count, t, lo, w = _label_stats(flat, a.ravel(), wall, n)
        np.testing.assert_array_equal(count, np.bincount(flat, minlength=n + 1))
        np.testing.assert_array_equal(t, top)
        np.testing.assert_array_equal(lo, low)
        np.testing.assert_array_equal(w, np.bincount(flat, weights=wall, minlength=n + 1))
