"""The compiled band-rectangle cover equals a plain row-merging reference (as sets), and each
rectangle's height is the highest cell it covers."""

from __future__ import annotations

import numpy as np
import pytest

from ecaaf.planning.obstacles import _band_rectangles, building_boxes


def _reference(mask: np.ndarray, band: np.ndarray) -> set[tuple[int, int, int, int]]:
    """Runs of one band along j, merged across i while the run stays identical (plain Python)."""
    done: set[tuple[int, int, int, int]] = set()
    open_: dict[tuple[int, int, int], int] = {}
    for i in range(mask.shape[0] + 1):
        runs = set()
        if i < mask.shape[0]:
            j = 0
            while j < mask.shape[1]:
                if mask[i, j]:
                    a = j
                    while j + 1 < mask.shape[1] and mask[i, j + 1] and band[i, j + 1] == band[i, a]:
                        j += 1
                    runs.add((a, j + 1, int(band[i, a])))
                j += 1
        for run in [r for r in open_ if r not in runs]:
            done.add((open_.pop(run), i, run[0], run[1]))
        for run in runs:
            open_.setdefault(run, i)
    return done


@pytest.mark.parametrize("seed", range(6))
def test_band_rectangles_equal_the_reference(seed: int) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(40):
        n, m = (int(v) for v in rng.integers(1, 30, 2))
        mask = rng.random((n, m)) < rng.uniform(0.2, 0.95)
        band = rng.integers(0, int(rng.integers(1, 4)), (n, m)).astype(np.int64)
        height = rng.uniform(0.0, 60.0, (n, m))
        rects, tops = _band_rectangles(mask, band, height)
        got = {tuple(int(v) for v in r) for r in rects}
        assert got == _reference(mask, band)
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
