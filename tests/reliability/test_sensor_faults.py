"""Sensor faults injected into the sim driver (`sim/fault`) during a landing:
frozen or non-finite wrist F/T, frozen or saturated strain, a stuck finger.

The primitive must stop with a reply naming the sensor (success false), and
the arm must not move after the failure.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from _reliability import Goal, StateLog, figure, is_mode, palm_of

from grasp_hal.hal.messages import Mode

#: (fault, value, words of the reason naming the sensor)
FAULTS = [
    ("ft_frozen", True, ("F/T", "frozen")),
    ("ft_nan", True, ("ft.force", "finite")),
    ("strain_frozen", True, ("strain", "frozen")),
    ("strain_saturated", 1, ("strain", "saturated")),
]
STILL_M = 0.002  # palm motion allowed after the failure (servo settling) [m]


@pytest.fixture(scope="module")
def rig(lockstep_stack):
    c = lockstep_stack.client()
    log = StateLog(c.session)
    yield lockstep_stack, c, log
    log.close()


def _start_landing(stack, c, log):  # noqa: ANN001
    c.reset(object="hammer", seed=0)
    goal = Goal(stack, "land", {})
    log.wait(is_mode(Mode.ACTIVE), timeout=10, start=len(log))
    time.sleep(0.5)  # under way: references taken, the hand moving down
    assert goal.ended_at is None, goal.reply
    return goal


def _still_after(log: StateLog, n0: int, clear, seconds: float = 0.6) -> tuple[float, float]:  # noqa: ANN001
    """Palm motion [m] from index n0 over `seconds`, then 0.2 s more after `clear()`
    (a driver in FAULT cannot read its joints: the states after the fault is
    cleared show where the arm went), and the palm speed at the end [m/s]."""
    time.sleep(seconds)
    clear()
    time.sleep(0.2)
    after = log.snapshot()[n0:]
    p = np.array([palm_of(s.state) for s in after[::4]] + [palm_of(after[-1].state)])
    moved = float(np.max(np.linalg.norm(p - p[0], axis=1)))
    tail = after[-25:]
    dt = tail[-1].state.t - tail[0].state.t
    speed = float(np.linalg.norm(palm_of(tail[-1].state) - palm_of(tail[0].state)) / dt)
    return moved, speed


@pytest.mark.parametrize("fault,value,words", FAULTS, ids=[f[0] for f in FAULTS])
def test_a_sensor_fault_stops_the_landing_with_a_clear_reason(rig, fault, value, words):
    stack, c, log = rig
    goal = _start_landing(stack, c, log)
    injected = time.monotonic()
    c.fault(fault, value)
    try:
        goal.join(15)
        assert goal.ended_at is not None, "the landing did not stop"
        n0 = len(log)
        reply = goal.reply if goal.reply is not None else goal.error.body
        in_fault = log.latest().state.mode
        moved, speed = _still_after(log, n0, lambda: c.fault(fault, None))
    finally:
        c.fault(fault, None)
    reason = str(reply.get("reason", ""))
    figure(
        f"sensor fault {fault}",
        f"stopped {(goal.ended_at - injected) * 1e3:.0f} ms after injection: "
        f"{reply.get('stage')} {reason!r}; palm moved {moved * 1e3:.2f} mm after",
    )
    assert reply.get("success") is False, reply
    assert all(w in reason for w in words), reason
    assert moved < STILL_M and speed < 0.002, (moved, speed)
    if fault == "ft_nan":  # the driver itself refuses non-finite readings: FAULT
        assert in_fault == Mode.FAULT, in_fault
    c.arm()  # the fault is cleared: the robot can be re-armed
    assert log.wait(is_mode(Mode.ACTIVE), timeout=5, start=len(log))


def test_a_stuck_finger_ends_the_hand_primitive_naming_it(rig):
    stack, c, log = rig
    c.reset(object="hammer", seed=0)
    c.fault("finger_stuck", 0)
    try:
        goal = Goal(stack, "hand", {"inner": [2.0, 2.0, 2.0], "speed": 1.5, "timeout_s": 10})
        goal.join(20)
        assert goal.ended_at is not None
        n0 = len(log)
        moved, _ = _still_after(log, n0, lambda: c.fault("finger_stuck", None), 0.3)
    finally:
        c.fault("finger_stuck", None)
    reply = goal.reply
    assert reply is not None, goal.error
    m = reply["metrics"]
    figure(
        "stuck finger (hand primitive)",
        f"success {reply['success']}, status {m.get('status')}, inner {np.round(m['inner'], 2)}",
    )
    # the hand reports the finger STALLED short of its goal; the others reach it
    assert reply["success"] is False and "F1" in reply["reason"], reply["reason"]
    assert m["status"][0] == "stalled" and m["inner"][0] < 1.5, m
    assert all(abs(x - 2.0) < 0.05 for x in m["inner"][1:]), m
    assert moved < STILL_M, moved


def test_a_stuck_finger_fails_the_grasp(rig):
    """A grasp from READY with nothing between the fingers and F1 jammed: the other
    two close on each other; the grasp must not call that an object."""
    stack, c, log = rig
    c.reset(object="hammer", seed=0)
    c.fault("finger_stuck", 0)
    try:
        goal = Goal(stack, "grasp", {})
        goal.join(40)
    finally:
        c.fault("finger_stuck", None)
    reply = goal.reply or goal.error.body
    figure("stuck finger (grasp, nothing to grasp)",
           f"success {reply.get('success')}: {reply.get('reason')!r} {reply.get('metrics', {}).get('final_inner')}")
    assert reply.get("success") is False, reply
