"""The field's obstacle inputs: the compiled block maxima equal the padded reshape."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.mark.parametrize(("rows", "cols"), [(200, 200), (197, 203), (210, 190)])
def test_block_max_equals_the_padded_reshape(rows: int, cols: int) -> None:
    """Blocks of 4 x 4 fine cells of a 50 x 50 grid: the raster padded with 0 or cropped."""
    from ecaaf.planning.field.inputs import block_max

    rng = np.random.default_rng(rows + cols)
    h = np.where(rng.random((rows, cols)) < 0.7, 0.0, rng.uniform(-5.0, 90.0, (rows, cols)))
    h[rng.integers(0, rows), rng.integers(0, cols)] = np.nan
    nx, ny, q = 50, 50, 4
    pad = np.zeros((nx * q, ny * q))
    pad[: h.shape[0], : h.shape[1]] = h[: nx * q, : ny * q]
    want = pad.reshape(nx, q, ny, q).max(axis=(1, 3))
    got = block_max(h, nx, ny, q)
    assert np.array_equal(want, got, equal_nan=True)
    assert np.isnan(got).sum() == (1 if np.isnan(pad).any() else 0)


@pytest.mark.parametrize(("rows", "cols"), [(200, 200), (197, 203), (210, 190)])
def test_block_min_equals_the_padded_reshape(rows: int, cols: int) -> None:
    """As the maxima: minima of 4 x 4 blocks, the raster padded with 0 (a block off the raster's
    edge is not solid) or cropped."""
    from ecaaf.planning.field.inputs import block_min

    rng = np.random.default_rng(rows * cols)
    h = np.where(rng.random((rows, cols)) < 0.3, 0.0, rng.uniform(-5.0, 90.0, (rows, cols)))
    h[rng.integers(0, rows), rng.integers(0, cols)] = np.nan
    nx, ny, q = 50, 50, 4
    pad = np.zeros((nx * q, ny * q))
    pad[: h.shape[0], : h.shape[1]] = h[: nx * q, : ny * q]
    want = pad.reshape(nx, q, ny, q).min(axis=(1, 3))
    got = block_min(h, nx, ny, q)
    assert np.array_equal(want, got, equal_nan=True)
    assert (got > 0).any() and (got <= 0).any()


def test_a_cell_is_solid_where_every_fine_cell_is_inflated_above_the_layer() -> None:
    """A 46 m roof (inflated 49 m) is solid at 40 m, not at 50 m where it is still blocked with
    the 2.5 m extra clearance over roofs; a cell the roof's margin only partly covers is blocked
    but not solid."""
    from ecaaf.planning.field import FieldGrid
    from ecaaf.planning.field.inputs import blocked_layers, solid_layers

    heights = np.zeros((40, 40))
    heights[8:32, 8:32] = 46.0  # the margin reaches x, y 5..34: cells 1..8 (4 m) of the field
    grid = FieldGrid.for_area(40.0, 40.0, 10.0, 50.0)
    blocked = blocked_layers(heights, 1.0, 3.0, grid, vertical_extra_m=2.5)
    solid = solid_layers(heights, 1.0, 3.0, grid)
    assert blocked[2:8, 2:8, :].all() and solid[2:8, 2:8, :4].all() and not solid[2:8, 2:8, 4].any()
    assert blocked[1, 4, :].all() and not solid[1, 4, :].any()  # x 4..8: fine cell 4 is free
    assert not (solid & ~blocked).any()
