"""Input validation shared by the comm models: one readable line naming the argument and range."""

from __future__ import annotations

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
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} contains NaN or infinity; allowed: [{lo}, {hi}]")
    if arr.size and (arr.min() < lo or arr.max() > hi):
        bad = arr.min() if arr.min() < lo else arr.max()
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
