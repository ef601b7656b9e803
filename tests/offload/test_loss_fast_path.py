"""One SINR value (the mission's case) gives the same loss as the array form, NaN rejected alike."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ecaaf.errors import InputError
from ecaaf.offload.model import loss_probability


@pytest.mark.parametrize("threshold_db", [-5.0, 0.0, 3.5])
def test_scalar_loss_equals_the_array_form(threshold_db: float) -> None:
    values = [
        *np.random.default_rng(1).normal(0.0, 8.0, 300),
        threshold_db,
        math.nextafter(threshold_db, -1e9),
    ]
    for v in [*values, math.inf, -math.inf]:
        fast = loss_probability(float(v), threshold_db)
        slow = loss_probability(np.array([v]), threshold_db)
        assert fast == slow and type(fast) is float


def test_scalar_nan_is_rejected() -> None:
    with pytest.raises(InputError, match="no NaN"):
        loss_probability(math.nan, 0.0)
