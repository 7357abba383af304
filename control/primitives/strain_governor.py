"""The strain governor: a held grasp's finger torque limits lowered to keep its strain under the
limit, and a primitive run under it (stopped, fingers held, past the limit)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Generator

import numpy as np

from grasp_hal.control.goals import Action, Outcome, Prim
from grasp_hal.control.primitives.fingers import held_where_stalled
from grasp_hal.hal.hand import HandCommand
from grasp_hal.hal.messages import StateMsg
from grasp_hal.hal.strain import RAW_MAX, RAW_MIN


def halted(state: StateMsg, outcome: Outcome, scale: float = 1.0) -> Generator[Action, StateMsg, Outcome]:
    """End a primitive at a limit: the arm still and every finger motor held where it
    is (HandCommand.hold, the fingers' torque limits times `scale`), not left driving
    on toward the goal it had (the command a goal leaves is the one the hand keeps).
    Returns `outcome`."""
    hold = HandCommand.hold(state.robot.hand)
    yield Action(xdot=np.zeros(6), hand=_scaled(hold, scale) if scale < 1.0 else hold)
    return outcome


class StrainGovernor:
    """Keeps a held grasp's strain under its limit by lowering the finger torque limits.

    The strain change of each finger is taken from `ref`, the gauges in free air
    (pick_and_place: at rest above the hover pose, before the landing), so that it
    is the finger's load, whatever the fingertips bore when the grasp began; without
    one, from the first `n_ref` readings it is given. While any finger's change is above `soft`, the scale of every
    finger's torque limit falls as exp(-rate t), down to `floor`; below
    `soft - hysteresis` it comes back by rate/4 per second, up to 1. Time, not
    ticks: the real hand's gauges are read every 12th cycle, and a reading is
    only counted when a new one comes. All three fingers together: a squeeze is
    an internal force, and one finger's strain climbs when the others push the
    object into it (a cellphone's edge driven into F3 by F1 and F2, 380 to 1500
    counts in 0.8 s, through the service). `max_delta` is the largest change
    seen, `delta` the newest; a saturated gauge is `saturated`, not a strain."""

    def __init__(self, soft: float, limit: float, rate: float = 15.0, floor: float = 0.3,
                 hysteresis: float = 100.0, n_ref: int = 10, ref: np.ndarray | None = None) -> None:
        self.soft, self.limit = soft, limit
        self.rate, self.floor, self.hysteresis = rate, floor, hysteresis
        self.n_ref = n_ref
        self._acc: list[np.ndarray] = []
        self.ref: np.ndarray | None = None if ref is None else np.asarray(ref, dtype=float).copy()
        self.scale = 1.0
        self.min_scale = 1.0
        self.delta = np.zeros(3)
        self.max_delta = np.zeros(3)
        self.saturated: list[int] | None = None
        self._last: np.ndarray | None = None
        self._t_last: float | None = None

    def update(self, state: StateMsg) -> float:
        """Take one state; returns the torque scale for the next command."""
        s = np.asarray(state.robot.strain.raw, dtype=float)
        t = float(state.robot.t)
        values = s.tolist()  # the tests below on plain floats: numpy's comparisons
        if max(values) >= RAW_MAX or min(values) <= RAW_MIN if all(map(math.isfinite, values)) \
                else np.any(s >= RAW_MAX) or np.any(s <= RAW_MIN):
            self.saturated = s.astype(int).tolist()
            return self.scale
        last = self._last
        if last is not None and (last.tolist() == values if last.shape == s.shape and s.ndim == 1
                                 else np.array_equal(s, last)):
            return self.scale  # no new reading since the last
        dt = 0.0 if self._t_last is None else max(0.0, t - self._t_last)
        self._last, self._t_last = s, t
        if self.ref is None:
            self._acc.append(s)
            if len(self._acc) >= self.n_ref:
                self.ref = np.mean(self._acc, axis=0)
            return self.scale
        self.delta = np.abs(s - self.ref)
        self.max_delta = np.maximum(self.max_delta, self.delta)
        d = float(np.max(self.delta))
        if self.soft > 0 and d > self.soft:
            self.scale = max(self.floor, self.scale * float(np.exp(-self.rate * dt)))
        elif d < self.soft - self.hysteresis:
            self.scale = min(1.0, self.scale + self.rate / 4 * dt)
        self.min_scale = min(self.min_scale, self.scale)
        return self.scale

    @property
    def over_limit(self) -> bool:
        return bool(np.max(self.max_delta) > self.limit)


def _scaled(cmd: HandCommand, scale: float) -> HandCommand:
    """`cmd` with the fingers' torque limits (not the spread's) times `scale`."""
    tq = cmd.max_torque.copy()
    tq[:3] *= scale
    return HandCommand(mode=cmd.mode, value=cmd.value, max_velocity=cmd.max_velocity, max_torque=tq)



def governed(gen: Prim, gov: StrainGovernor, stage: str) -> Prim:
    """Run the primitive `gen` under the strain governor `gov`: every hand command it
    sends goes out with the governor's torque scale; the last one is sent again,
    scaled anew, when the scale moves by 2 % (a finger that stalled meanwhile kept
    where it is, from then on); a strain change above the governor's limit, or a
    saturated gauge, stops it (arm still, finger motors held at the scaled limits:
    `halted`) with `success: false`; the outcome's `max_strain_delta` includes what
    the governor saw while `gen` ran."""
    try:
        action = next(gen)
    except StopIteration as stop:  # ended before its first tick
        return stop.value
    last: HandCommand | None = None
    sent = 1.0
    span = np.zeros(3)
    state: StateMsg | None = None
    while True:
        hand = action.hand
        if hand is not None:  # the primitive's own command
            last, sent = hand, gov.scale
            if sent < 1.0:
                hand = _scaled(hand, sent)
        elif last is not None and state is not None and abs(gov.scale - sent) > 0.02:
            last = held_where_stalled(last, state)
            sent = gov.scale
            hand = _scaled(last, sent)
        state = yield action if hand is action.hand else dataclasses.replace(action, hand=hand)
        gov.update(state)
        span = np.maximum(span, gov.delta)
        why = None
        if gov.saturated is not None:
            why = f"sensor fault: strain gauge saturated: {gov.saturated}"
        elif gov.over_limit:
            why = f"strain above limit ({gov.limit:g} counts)"
        if why is not None:
            gen.close()
            return (yield from halted(state, Outcome(
                False, stage, why, {"max_strain_delta": span.tolist(), "torque_scale_min": gov.min_scale}),
                scale=gov.scale))
        try:
            action = gen.send(state)
        except StopIteration as stop:
            out: Outcome = stop.value
            m = dict(out.metrics)
            m["max_strain_delta"] = np.maximum(m.get("max_strain_delta", [0.0] * 3), span).tolist()
            m["torque_scale_min"] = gov.min_scale
            return Outcome(out.success, out.stage, out.reason, m)
