"""Exact segment LoS against an independent dense sampler, and the documented tie rule."""

from __future__ import annotations

import numpy as np
import pytest

from ecaaf.errors import InputError
from ecaaf.geometry.los import ASSUMED_LOS, LOS, NLOS, segment_states, true_los
from ecaaf.mapping.explored import ExploredMap
from geometry.los_bruteforce import states as brute_states


def random_bounds(rng: np.random.Generator, n: int, c: float) -> tuple[np.ndarray, np.ndarray]:
    """A blocky city (integer heights, so roofs tie with lattice segments) and an interval map."""
    truth = np.zeros((n, n))
    for _ in range(rng.integers(3, 9)):
        i0, j0 = rng.integers(0, n - 2, size=2)
        w, h = rng.integers(1, 6, size=2)
        truth[i0 : i0 + w, j0 : j0 + h] = np.maximum(truth[i0 : i0 + w, j0 : j0 + h], rng.integers(1, 30))
    lower, upper = truth.copy(), truth.copy()
    unknown = rng.random((n, n)) < 0.3
    lower[unknown] = np.floor(truth[unknown] * rng.random(unknown.sum()))
    upper[unknown] = truth[unknown] + rng.integers(0, 20, unknown.sum())
    return lower, upper


def lattice_segments(rng: np.random.Generator, k: int, span_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Segments with quarter-metre endpoints (many exact edge/corner/roof ties), a few outside."""
    q = lambda lo, hi, size: np.round(rng.uniform(lo, hi, size) * 4) / 4  # noqa: E731
    p0 = np.stack([q(-2, span_m + 2, k), q(-2, span_m + 2, k), q(0, 35, k)], axis=1)
    p1 = np.stack([q(-2, span_m + 2, k), q(-2, span_m + 2, k), q(0, 35, k)], axis=1)
    kind = rng.integers(0, 6, k)
    p1[kind == 1, :2] = p0[kind == 1, :2]  # vertical
    p1[kind == 2, :2] = np.floor(p0[kind == 2, :2]) + q(0, 1, (int((kind == 2).sum()), 2))  # same cell-ish
    p1[kind == 3, 0] = p0[kind == 3, 0] = np.round(p0[kind == 3, 0])  # along a grid line in y
    p1[kind == 4, 2] = p0[kind == 4, 2] = np.round(p0[kind == 4, 2])  # level (roof-height ties)
    diag = kind == 5  # through lattice corners at 45 degrees
    p0[diag, :2] = np.round(p0[diag, :2])
    p1[diag, :2] = p0[diag, :2] + rng.choice([-1, 1], (int(diag.sum()), 2)) * rng.integers(
        1, 12, (int(diag.sum()), 1)
    )
    return p0, p1


@pytest.mark.parametrize("cell_m", [1.0, 2.0])
def test_matches_dense_sampler_on_random_cities(cell_m: float) -> None:
    rng = np.random.default_rng(7)
    n, disagreements, total = 20, 0, 0
    for _ in range(8):
        lower, upper = random_bounds(rng, n, cell_m)
        p0, p1 = lattice_segments(rng, 400, n * cell_m)
        exact = segment_states(lower, upper, cell_m, p0, p1)
        sampled = brute_states(lower, upper, cell_m, p0, p1, 2000)
        # A sample is a real point: whatever the sampler sees blocked, the exact kernel must too.
        assert np.all(exact >= sampled)
        miss = np.nonzero(exact != sampled)[0]
        if miss.size:  # thin penetrations between samples: a 500x finer sampler must find them
            fine = brute_states(lower, upper, cell_m, p0[miss], p1[miss], 1_000_000)
            np.testing.assert_array_equal(exact[miss], fine)
        disagreements += miss.size
        total += p0.shape[0]
        assert {LOS, ASSUMED_LOS, NLOS} <= set(np.unique(exact).tolist())
    assert disagreements < 0.02 * total


def test_tie_rule_cases() -> None:
    H = np.zeros((10, 10))
    H[3:5, 3:5] = 10.0  # a 2 x 2 m building, 10 m high, over [3, 5] x [3, 5]
    cases = [
        ((0.5, 3.5, 5), (9.5, 3.5, 5), NLOS),  # straight through
        ((0.5, 3.5, 10), (9.5, 3.5, 10), LOS),  # exactly at roof height: grazing is clear
        ((0.5, 3.5, 9.999), (9.5, 3.5, 10), NLOS),
        ((3, 0, 5), (3, 9, 5), LOS),  # along the west wall face (edge between h=0 and h=10)
        ((4, 0, 5), (4, 9, 5), NLOS),  # along an interior edge of the building: both sides 10 m
        ((0, 6, 5), (6, 0, 5), LOS),  # through the corner (3, 3)... only touching
        ((2, 2, 5), (6, 6, 5), NLOS),  # diagonal through the interior
        ((5, 5, 0), (5, 5, 30), LOS),  # vertical on the NE corner: three neighbours are ground
        ((4, 4, 0), (4, 4, 30), NLOS),  # vertical on the building's interior corner
        ((3.5, 3.5, 12), (3.5, 3.5, 30), LOS),  # vertical above the roof
        ((3.2, 3.2, 5), (3.8, 3.9, 6), NLOS),  # within one cell, inside
        ((3, 3.5, 5), (0.5, 3.5, 5), LOS),  # endpoint on the west face, going away
        ((3, 3.5, 5), (4.5, 3.5, 5), NLOS),  # endpoint on the face, going in
        ((3.5, 3.5, 10), (9, 9, 30), LOS),  # endpoint on the roof, going up and away
        ((-20, 3.5, 5), (-1, 3.5, 5), LOS),  # entirely outside the raster: ground only
        ((-20, 3.5, 5), (30, 3.5, 5), NLOS),  # crossing the raster from outside
        ((3.5, 3.5, 5), (3.5, 3.5, 5), NLOS),  # a single point inside the building
    ]
    p0 = np.array([c[0] for c in cases], dtype=float)
    p1 = np.array([c[1] for c in cases], dtype=float)
    want = np.array([c[2] for c in cases])
    np.testing.assert_array_equal(segment_states(H, H, 1.0, p0, p1), want)
    np.testing.assert_array_equal(segment_states(H, H, 1.0, p1, p0), want)  # symmetric


def test_interval_semantics_and_true_los() -> None:
    from ecaaf.config import Scenario
    from ecaaf.world.city import generate_manhattan

    city = generate_manhattan(Scenario())
    rng = np.random.default_rng(3)
    p0 = np.column_stack([rng.uniform(0, 400, (500, 2)), rng.uniform(10, 50, 500)])
    bs = city.stations[0].position_m
    truth = ExploredMap.from_truth(city.heights_m, city.cell_m)
    s_true = segment_states(truth.lower_m, truth.upper_m, truth.cell_m, p0, bs)
    assert set(np.unique(s_true).tolist()) == {LOS, NLOS}  # a known map has no assumed LoS
    np.testing.assert_array_equal(true_los(city, p0, bs), s_true == LOS)
    empty = ExploredMap.empty(city.shape, city.cell_m, prior_max_m=150.0)
    s_empty = segment_states(empty.lower_m, empty.upper_m, empty.cell_m, p0, bs)
    assert np.all(s_empty == ASSUMED_LOS)
    high = np.column_stack([p0[:, :2], np.full(500, 160.0)])
    above = segment_states(
        empty.lower_m, empty.upper_m, empty.cell_m, high, high + np.array([0.0, 0.0, 10.0])
    )
    assert np.all(above == LOS)  # above the prior everywhere


def test_bad_input() -> None:
    H = np.zeros((4, 4))
    with pytest.raises(InputError, match="NaN"):
        segment_states(H, H, 1.0, np.array([np.nan, 0, 0]), np.array([1.0, 1, 1]))
    with pytest.raises(InputError, match="below ground"):
        segment_states(H, H, 1.0, np.array([0, 0, -1.0]), np.array([1.0, 1, 1]))
    with pytest.raises(InputError, match="shape"):
        segment_states(H, np.zeros((3, 4)), 1.0, np.zeros(3), np.ones(3))
