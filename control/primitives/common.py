"""Pieces shared by the primitives: sensing (filtered wrist force, strain
contacts), finger commands, and small motion generators."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Generator
from typing import Any

import numpy as np

from grasp_hal.control import _fast
from grasp_hal.control.goals import Action, Context, Outcome
from grasp_hal.control.osc import pose_error
from grasp_hal.hal.hand import FingerStatus, HandCommand, HandMode
from grasp_hal.hal.messages import StateMsg
from grasp_hal.hal.strain import RAW_MAX, RAW_MIN

Prim = Generator[Action, StateMsg, Outcome]


class GuardTripped(RuntimeError):
    """A guarded move met something (raised out of `move_to_pose`)."""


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


def held_where_stalled(cmd: HandCommand, state: StateMsg) -> HandCommand:
    """`cmd` with every finger the hand reports STALLED kept where its motor is: a
    stalled puck has stopped its move and holds, and its old goal sent again would
    start the move again."""
    h = state.robot.hand
    stalled = [i for i in range(3) if h.status[i] == FingerStatus.STALLED and cmd.mode[i] == HandMode.POSITION]
    if not stalled:
        return cmd
    value = cmd.value.copy()
    motor = h.motor_position()
    for i in stalled:
        value[i] = motor[i]
    return HandCommand(mode=cmd.mode, value=value, max_velocity=cmd.max_velocity, max_torque=cmd.max_torque)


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


def finger_cmd(inner: tuple[float, float, float] | np.ndarray, spread: float,
               speed: float = 1.0, torque: float | np.ndarray = 1.8,
               modes: tuple[HandMode, ...] | None = None) -> HandCommand:
    """Position command for the three fingers and the spread; `torque` is one limit for
    all fingers or one per finger."""
    tq = np.broadcast_to(np.asarray(torque, dtype=float), (3,))
    return HandCommand(
        mode=modes or (HandMode.POSITION,) * 4,  # type: ignore[arg-type]
        value=np.array([*inner, spread], dtype=float),
        max_velocity=np.array([speed, speed, speed, 2.0]),
        max_torque=np.array([*tq, 1.0]),
    )


def all_settled(state: StateMsg, fingers: range = range(3)) -> bool:
    st = state.robot.hand.status
    return all(st[i] in (FingerStatus.REACHED, FingerStatus.STALLED) for i in fingers)


def move_to_pose(ctx: Context, pos_d: np.ndarray, rot_d: np.ndarray, *, speed: float = 0.10,
                 ang_speed: float = 0.5, tol: float = 0.004, ang_tol: float = 0.02,
                 timeout_s: float = 20.0, hand: HandCommand | None = None,
                 first: StateMsg | None = None, i_limit: float = 0.02,
                 i_after_cap: bool = False, gain: float = 4.0,
                 support: PayloadSupport | None = None,
                 guard: Callable[[StateMsg], bool] | None = None,
                 record: str | None = None, accel: float = 0.0) -> Generator[Action, StateMsg, bool]:
    """Servo the palm to (pos_d, rot_d) with a saturated P law on the velocity screw.

    The integral (clipped to `i_limit`) takes up what the velocity loop leaves,
    e.g. a payload's weight; with `i_after_cap` it is added after the speed cap,
    so a heavy payload cannot stall the hand with the capped demand, and it
    integrates only while the P demand is under the cap (no wind-up over a long
    move: the hand moves at `speed`). `gain` [1/s]
    sets how fast the last centimetres close (time constant 1/gain). `support`
    carries a held payload's weight. `guard(state)` True stops the move by
    raising GuardTripped (a guarded move). `record` names the stage whose time series
    gets a row per tick (palm position, commanded speed, raw strains, finger angles
    and status, the payload the arm carries). `accel` > 0 [m/s^2] ramps the speed cap
    up from zero at the start (a held object is not jerked; the stop is the P law's
    exponential approach, `gain` * speed at most)."""
    state = first if first is not None else (yield Action(hand=hand))
    t0 = state.robot.t
    k, ki = gain, 1.5
    integral = np.zeros(6)
    while True:
        pose = ctx.robot.palm_pose()
        e = pose_error(pose.pos, pose.rot, pos_d, rot_d)
        if _fast.norm(e[:3]) < tol and _fast.norm(e[3:]) < ang_tol:
            return True
        if state.robot.t - t0 > timeout_s:
            return False
        if guard is not None and guard(state):
            raise GuardTripped("contact")
        # the integral takes up what the velocity loop leaves (e.g. a payload's weight);
        # with i_after_cap only where the P demand is under the cap (conditional
        # integration): integrating a long move's error drove the hand at up to
        # speed + ki * i_limit (a transport asked for 0.10 m/s ran at 0.15-0.25 m/s
        # and stopped hard at the destination, shaking a cellphone out of the hand)
        if i_after_cap:
            de = e * ctx.dt
            if _fast.norm(k * e[:3]) > speed:
                de[:3] = 0.0
            if _fast.norm(k * e[3:]) > ang_speed:
                de[3:] = 0.0
            integral = _fast.clip(integral + de, -i_limit, i_limit)
            v, w = k * e[:3], k * e[3:]
        else:
            integral = _fast.clip(integral + e * ctx.dt, -i_limit, i_limit)
            v = k * e[:3] + ki * integral[:3]
            w = k * e[3:] + ki * integral[3:]
        nv, nw = _fast.norm(v), _fast.norm(w)
        cap = speed if accel <= 0 else min(speed, accel * (state.robot.t - t0 + ctx.dt))
        if nv > cap:
            v *= cap / nv
        if nw > ang_speed:
            w *= ang_speed / nw
        if i_after_cap:
            v = v + ki * integral[:3]
            w = w + ki * integral[3:]
        load = support.update(state, ctx.robot.ft_rotation()) if support is not None else None
        if record is not None:
            h = state.robot.hand
            ctx.record(t=state.robot.t, stage=record, pos=pose.pos, v=float(_fast.norm(v)),
                       strain_raw=list(state.robot.strain.raw), inner=h.inner,
                       status=[int(s) for s in h.status[:3]],
                       payload_n=None if load is None else float(load[2]))
        state = yield Action(xdot=np.concatenate([v, w]), hand=hand, load=load)
        hand = None


def hold_for(seconds: float, hand: HandCommand | None = None,
             first: StateMsg | None = None, support: PayloadSupport | None = None,
             ctx: Context | None = None) -> Generator[Action, StateMsg, StateMsg]:
    state = first if first is not None else (yield Action(hand=hand))
    t0 = state.robot.t
    while state.robot.t - t0 < seconds:
        load = support.update(state, ctx.robot.ft_rotation()) if support is not None and ctx is not None else None
        state = yield Action(xdot=np.zeros(6), hand=hand, load=load)
        hand = None
    return state


def measure_free_force(ctx: Context) -> Generator[Action, StateMsg, StateMsg]:
    """Hold still, then store the empty hand's wrist force (base frame) in
    ctx.memory["f_free"]: the reference the lift and the release weigh the payload by."""
    ff = ForceFilter(ctx.dt, cutoff_hz=5.0)
    state = yield from hold_for(0.3)
    acc = []
    n = states_in(ctx.dt, 0.1)
    for _ in range(n):
        acc.append(ff.update(state, ctx.robot.ft_rotation()))
        state = yield Action(xdot=np.zeros(6))
    ctx.memory["f_free"] = np.mean(acc[n // 2:], axis=0)  # the filter settled
    return state


def summary(values: np.ndarray) -> list[float]:
    return [float(x) for x in np.asarray(values).ravel()]


def new_metrics() -> dict[str, Any]:
    return {"max_strain_delta": [0.0, 0.0, 0.0], "max_wrist_force_n": 0.0}


def station_keep(robot, pos0: np.ndarray, rot0: np.ndarray, axis: np.ndarray,  # noqa: ANN001
                 k_pos: float = 2.0, k_rot: float = 2.0, max_speed: float = 0.04) -> np.ndarray:
    """Velocity screw that holds the palm where it was (`pos0`, `rot0`) in every direction
    but the compliant `axis` [unit vector]: the paper's compliant screws are zero there,
    and a pure velocity command lets the arm creep (model error, payload, friction at the
    fingertips). A proportional correction keeps them zero in position, not only in rate."""
    pose = robot.palm_pose()
    e = pose_error(pose.pos, pose.rot, pos0, rot0)
    et = e[:3] - np.dot(e[:3], axis) * axis
    v = k_pos * et
    nv = _fast.norm(v)
    if nv > max_speed:
        v *= max_speed / nv
    return np.concatenate([v, _fast.clip(k_rot * e[3:], -0.2, 0.2)])


def look_again(ctx: Context, state: StateMsg, wait_s: float):  # noqa: ANN201
    """Hold still and ask the perception source for a fresh look (Action.perceive).

    Waits `wait_s` of robot time whatever happens, so that the primitive goes on
    at the same tick however fast the answer comes (a lockstep trial stays the
    same trial); a look that comes later is not used. Returns (looked, state):
    looked is True when the goal's perception was replaced."""
    before = ctx.perception
    t0 = state.robot.t
    ctx.look_open = True
    try:
        state = yield Action(xdot=np.zeros(6), perceive=True)
        while state.robot.t - t0 < wait_s - 1e-9:
            state = yield Action(xdot=np.zeros(6))
    finally:
        ctx.look_open = False  # a later answer is dropped
    return ctx.perception is not before, state
