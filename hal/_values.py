"""Helpers for frozen value types holding small float vectors."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def frozen_vector(name: str, value: Sequence[float] | FloatArray, size: int) -> FloatArray:
    """Return `value` as a read-only float64 array of `size`, or raise ValueError naming `name`."""
    arr = np.array(value, dtype=np.float64).reshape(-1)
    if arr.shape != (size,):
        raise ValueError(f"{name}: expected {size} values, got {arr.shape[0]}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: values must be finite, got {arr.tolist()}")
    arr.setflags(write=False)
    return arr


def finite(name: str, value: float) -> float:
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name}: must be finite, got {value!r}")
    return v
