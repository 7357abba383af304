"""Helpers for frozen value types holding small float vectors."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

_F64 = np.float64
_F64_DTYPE = np.dtype(np.float64)
_isfinite = math.isfinite
_T = TypeVar("_T")


def frozen_vector(name: str, value: Sequence[float] | FloatArray, size: int) -> FloatArray:
    """Return `value` as a read-only float64 array of `size`, or raise ValueError naming `name`.

    A copy (the caller's array may change later), unless `value` already is a
    read-only float64 array of `size` that owns its memory (a frozen vector:
    taken as it is, checked for finiteness again). The finite check is one pass
    over the values: on vectors this small, cheaper than numpy's reductions.
    """
    if type(value) is np.ndarray and value.shape == (size,):
        flags = value.flags
        if value.dtype is _F64_DTYPE and not flags.writeable and flags.owndata:
            arr = value
        else:
            arr = value.astype(_F64)  # a copy, whatever the dtype
    else:
        arr = np.array(value, dtype=_F64).reshape(-1)
        if arr.shape != (size,):
            raise ValueError(f"{name}: expected {size} values, got {arr.shape[0]}")
    values = arr.tolist()
    if not all(map(_isfinite, values)):
        raise ValueError(f"{name}: values must be finite, got {values}")
    if arr is not value:
        arr.setflags(write=False)
    return arr


def finite(name: str, value: float) -> float:
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name}: must be finite, got {value!r}")
    return v


def trusted(cls: type[_T], **fields: Any) -> _T:
    """An instance of the frozen dataclass `cls` holding `fields` as they are, without
    its `__post_init__`: for values checked and converted exactly as that would (every
    field given; vectors read-only finite float64 arrays of their size that own their
    memory, as `frozen_vector` returns; enums as members), so not checked twice."""
    obj = object.__new__(cls)
    obj.__dict__.update(fields)
    return obj
