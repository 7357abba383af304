"""Small timing statistics (latency, tick time) for the nodes and the bench."""

from __future__ import annotations

from typing import Any

import numpy as np


class Percentiles:
    """Collects samples (bounded: the newest `capacity` are kept) and summarises them."""

    def __init__(self, capacity: int = 1_000_000) -> None:
        self.capacity = capacity
        self._values: list[float] = []
        self.count = 0

    def add(self, value: float) -> None:
        self.count += 1
        if len(self._values) >= self.capacity:
            del self._values[: self.capacity // 2]
        self._values.append(value)

    def summary(self, scale: float = 1.0, digits: int = 1) -> dict[str, Any]:
        return summarize(self._values, scale, digits, self.count)


def summarize(
    values: list[float] | np.ndarray, scale: float = 1.0, digits: int = 1, count: int | None = None
) -> dict[str, Any]:
    """{"n", "p50", "p90", "p99", "max", "mean"} of `values` times `scale`."""
    a = np.asarray(values, dtype=float) * scale
    n = int(count if count is not None else a.size)
    if a.size == 0:
        return {"n": n, "p50": None, "p90": None, "p99": None, "max": None, "mean": None}
    p50, p90, p99 = np.percentile(a, [50, 90, 99])
    return {
        "n": n,
        "p50": round(float(p50), digits),
        "p90": round(float(p90), digits),
        "p99": round(float(p99), digits),
        "max": round(float(a.max()), digits),
        "mean": round(float(a.mean()), digits),
    }
