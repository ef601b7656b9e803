"""Input validation shared by the comm models: one readable line naming the argument and range."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ecaaf.errors import InputError


def finite_array(value: Any, name: str, lo: float = -np.inf, hi: float = np.inf) -> NDArray[np.float64]:
    """``value`` as a float64 array, all finite and in ``[lo, hi]``; else :class:`InputError`."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be numeric; allowed: [{lo}, {hi}]") from None
    if not arr.size:
        return arr
    # Two reductions decide everything (this runs tens of thousands of times per mission): a
    # NaN propagates into both the minimum and the maximum, an infinity shows in one of them.
    mn, mx = float(arr.min()), float(arr.max())
    if not (math.isfinite(mn) and math.isfinite(mx)):
        raise InputError(f"{name} contains NaN or infinity; allowed: [{lo}, {hi}]")
    if mn < lo or mx > hi:
        bad = mn if mn < lo else mx
        raise InputError(f"{name} = {bad:g} is out of range; allowed: [{lo}, {hi}]")
    return arr


def positions(value: Any, name: str) -> NDArray[np.float64]:
    """Finite positions ``(..., 3)`` in metres."""
    arr = finite_array(value, name)
    if arr.ndim == 0 or arr.shape[-1] != 3:
        raise InputError(f"{name} must have shape (..., 3) = (x, y, z) in metres; got {arr.shape}")
    return arr


def bool_array(value: Any, name: str) -> NDArray[np.bool_]:
    arr = np.asarray(value)
    if arr.dtype != np.bool_:
        raise InputError(
            f"{name} must be a boolean array; allowed: True (LoS), False (NLoS); got dtype {arr.dtype}"
        )
    return arr
