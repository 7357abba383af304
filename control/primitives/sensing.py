"""What the primitives sense: the filtered wrist force, a held payload's weight, strain contacts
with their fault checks, and the strain a primitive spanned."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from grasp_hal.control.goals import Outcome, Prim
from grasp_hal.hal.messages import StateMsg
from grasp_hal.hal.strain import RAW_MAX, RAW_MIN


class SensorFault(RuntimeError):
    """A sensor reading is stale, frozen, saturated or non-finite."""


def states_in(dt: float, seconds: float) -> int:
    """How many of the controller's states span `seconds` at its period `dt` (at least
    one): counts of states are durations, whatever the controller's rate."""
    return max(1, round(seconds / dt))


class ForceFilter:
    """First-order low-pass of the wrist force, in the base frame [N].

    OWD filters the F/T at 20 Hz; the default cutoff here is the same.
    """

    def __init__(self, dt: float, cutoff_hz: float = 20.0) -> None:
        tau = 1.0 / (2 * np.pi * cutoff_hz)
        self.a = dt / (tau + dt)
        self.value: np.ndarray | None = None
        self._last_raw: np.ndarray | None = None
        self._same = 0
        self._frozen_after = states_in(dt, 0.1)

    def update(self, state: StateMsg, ft_rot: np.ndarray) -> np.ndarray:
        raw = state.robot.ft.force
        values = raw.tolist()
        if not all(map(math.isfinite, values)):
            raise SensorFault("wrist F/T reading is not finite")
        last = self._last_raw
        # np.array_equal of two finite vectors, by their values
        if last is not None and (last.tolist() == values if last.shape == raw.shape
                                 else np.array_equal(raw, last)):
            self._same += 1
            if self._same > self._frozen_after:  # 100 ms of bit-identical noisy readings: frozen
                raise SensorFault("wrist F/T reading frozen for 100 ms")
        else:
            self._same = 0
        self._last_raw = raw
        f = ft_rot @ raw  # sensor frame -> base frame
        self.value = f if self.value is None else (1 - self.a) * self.value + self.a * f
        return self.value


class PayloadSupport:
    """The weight of a held payload, from the wrist F/T, as a load the arm supplies.

    The arm's model knows the arm and the hand, not what the hand holds; without
    this the velocity loop needs a large velocity error to carry a heavy object
    and the hand lags centimetres behind its goal. Only the vertical component
    that holds the payload *up* is passed on, clipped to `cap` [N], so a contact
    pushing the hand up (fingertips on the table) can never be fed back into a
    push down. `f_free` is the wrist force with the hand empty (base frame)."""

    def __init__(self, dt: float, f_free: np.ndarray | None, cap: float, cutoff_hz: float = 3.0) -> None:
        self.ff = ForceFilter(dt, cutoff_hz)
        self.f_free = f_free
        self.cap = cap
        self.load = np.zeros(3)
        self.frozen = False

    def update(self, state: StateMsg, ft_rot: np.ndarray) -> np.ndarray | None:
        if self.f_free is None:
            return None
        if not self.frozen:
            f = self.ff.update(state, ft_rot)
            self.load = np.array([0.0, 0.0, min(self.cap, max(0.0, float(f[2] - self.f_free[2])))])
        return self.load


class StrainWatch:
    """Strain change from a reference, contact flags with hysteresis, fault checks."""

    def __init__(self, threshold: float, limit: float, dt: float = 0.002) -> None:
        self.threshold = threshold
        self.limit = limit
        # a contact is 6 ms of strain change over the threshold; 200 ms of bit-identical
        # readings a frozen gauge
        self._contact_after = states_in(dt, 0.006)
        self._frozen_after = states_in(dt, 0.2)
        self.ref: np.ndarray | None = None
        self._acc: list[np.ndarray] = []
        self.contact = np.zeros(3, dtype=bool)
        self._count = np.zeros(3, dtype=int)
        self._last: np.ndarray | None = None
        self._same = 0
        self.max_delta = np.zeros(3)

    def record_ref(self, state: StateMsg, n: int = 10) -> bool:
        """Accumulate reference samples; True once `n` are in."""
        self._acc.append(np.array(state.robot.strain.raw, dtype=float))
        if len(self._acc) >= n:
            self.ref = np.mean(self._acc, axis=0)
            return True
        return False

    def update(self, state: StateMsg) -> np.ndarray:
        s = np.array(state.robot.strain.raw, dtype=float)
        values = s.tolist()  # the tests below on plain floats: numpy's comparisons
        if max(values) >= RAW_MAX or min(values) <= RAW_MIN if all(map(math.isfinite, values)) \
                else np.any(s >= RAW_MAX) or np.any(s <= RAW_MIN):
            raise SensorFault(f"strain gauge saturated: {s.astype(int).tolist()}")
        last = self._last
        if last is not None and (last.tolist() == values if last.shape == s.shape and s.ndim == 1
                                 else np.array_equal(s, last)):
            self._same += 1
            if self._same > self._frozen_after:
                raise SensorFault("strain readings frozen for 200 ms")
        else:
            self._same = 0
        self._last = s
        assert self.ref is not None
        d = np.abs(s - self.ref)
        self.max_delta = np.maximum(self.max_delta, d)
        on = d > self.threshold
        off = d < self.threshold * 0.5
        self._count = np.where(on, self._count + 1, np.where(off, 0, self._count))
        # latched: a finger that has touched stays down (Algorithm 1 only sets flags)
        self.contact = self.contact | (self._count >= self._contact_after)
        return d


def strain_spanned(body: Prim, n_ref: int = 10) -> Prim:
    """Run the primitive `body` and put in its outcome's `max_strain_delta` the largest
    change of each finger's strain from the mean of its first `n_ref` states (the
    fingers as the primitive found them), for a primitive that watches no gauge
    itself (the geometric baseline): what the fingers felt is measured either way.
    Only measured: no limit, no fault check, nothing the body sees changes."""
    acc: list[np.ndarray] = []
    ref: np.ndarray | None = None
    span = np.zeros(3)
    try:
        action = next(body)
        while True:
            state = yield action
            s = np.array(state.robot.strain.raw, dtype=float)
            if ref is None:
                acc.append(s)
                if len(acc) >= n_ref:
                    ref = np.mean(acc, axis=0)
            else:
                span = np.maximum(span, np.abs(s - ref))
            try:
                action = body.send(state)
            except StopIteration as stop:
                outcome: Outcome = stop.value
                break
    finally:
        body.close()
    metrics = dict(outcome.metrics)
    metrics["max_strain_delta"] = np.maximum(metrics.get("max_strain_delta", [0.0] * 3), span).tolist()
    return Outcome(outcome.success, outcome.stage, outcome.reason, metrics)


def summary(values: np.ndarray) -> list[float]:
    return [float(x) for x in np.asarray(values).ravel()]


def new_metrics() -> dict[str, Any]:
    return {"max_strain_delta": [0.0, 0.0, 0.0], "max_wrist_force_n": 0.0}
