"""The driver refreshes the velocity feedback of a command with its newest
measurement (`CommandMsg.damping`, `dq_ref`; services/driver_core.py).

Computed torque with velocity feedback (Eq. 2) on the WAM's wrist is a fast
loop: J7 with the hand has about 0.01 kg m^2, so K_qd = 1.5 N m s/rad is a time
constant of ~6 ms. Fed back over a transport that is one tick late, that loop
oscillates and J7 trips the driver's 2.5 rad/s limit (seen on the loaded CI
machine in realtime). With the term refreshed at the driver's tick a late
command damps with the velocity the arm has now.
"""

from __future__ import annotations

import collections

import msgpack
import numpy as np
import pytest

from grasp_hal.control.engine import Engine
from grasp_hal.hal.arm import ArmCommand
from grasp_hal.hal.driver import create_driver
from grasp_hal.hal.errors import MessageError
from grasp_hal.hal.hand import HandCommand, HandMode
from grasp_hal.hal.messages import CommandMsg, Mode, decode_command, decode_state, encode_command, encode_state, unpack
from grasp_hal.runtime.core_config import CoreConfig
from grasp_hal.runtime.driver_core import DriverCore

CLOSE = ("hand", {"inner": [1.6, 1.6, 1.6], "spread": 0.0, "speed": 2.0})
MOVE = ("move", {"pos": [0.5, 0.1, -0.05], "speed": 0.2})


def _core() -> DriverCore:
    d = create_driver("sim")
    d.configure()
    return DriverCore(d, CoreConfig(clock="lockstep", control_period=0.002, watchdog=0.010))


@pytest.fixture
def core():
    c = _core()
    yield c
    c.driver.shutdown()


def _hand() -> HandCommand:
    return HandCommand(mode=(HandMode.POSITION,) * 4, value=np.array([0.7, 0.7, 0.7, 1.047]))


def _armed(core: DriverCore):
    core.arm(now=0.0)
    s = core.tick(None, 0.0)
    return core.tick(CommandMsg(seq=s.seq, arm=ArmCommand(tau=np.zeros(7)), hand=_hand()), 0.0)


def test_a_fresh_command_is_applied_as_sent_and_a_held_one_is_refreshed(core):
    s = _armed(core)
    kd = np.array([60.0, 60.0, 30.0, 30.0, 6.0, 6.0, 1.5])
    tau = np.array([0.0, -30.0, 0.0, 5.0, 0.0, 0.5, 0.01])
    dq = s.robot.arm.dq
    s = core.tick(CommandMsg(seq=s.seq, arm=ArmCommand(tau=tau), hand=_hand(), damping=kd, dq_ref=dq), 0.0)
    np.testing.assert_array_equal(core.driver.arm.tau_cmd, tau)  # same velocity: the same numbers
    dq_now = s.robot.arm.dq
    assert np.abs(dq_now - dq).max() > 0  # the arm moved in that tick
    core.tick(None, 0.0)  # no new command: the held one, damped at the newest velocity
    np.testing.assert_allclose(core.driver.arm.tau_cmd, tau + kd * (dq - dq_now), rtol=0, atol=1e-12)


def test_damping_above_the_drivers_limit_is_clamped_and_counted(core):
    s = _armed(core)
    kd = np.full(7, 1e3)
    clamped = core.count.clamped
    core.tick(CommandMsg(seq=s.seq, arm=ArmCommand(tau=np.zeros(7)), hand=_hand(), damping=kd,
                         dq_ref=s.robot.arm.dq + 0.01), 0.0)
    assert core.count.clamped == clamped + 1
    expected = np.clip(core.config.limits.max_damping * 0.01, -core.config.limits.joints.torque,
                       core.config.limits.joints.torque)
    np.testing.assert_allclose(core.driver.arm.tau_cmd, expected)


def test_damping_and_its_velocity_go_together():
    with pytest.raises(ValueError, match="both or neither"):
        CommandMsg(seq=0, arm=ArmCommand(tau=np.zeros(7)), hand=_hand(), damping=np.zeros(7))


def _late_loop(goal: tuple, late_ticks: int, refresh: bool, ticks: int = 500):
    """The Engine running `goal` (closing the fingers, a move) while its commands
    reach the driver `late_ticks` ticks after the state they answer (through the
    wire codecs)."""
    core = _core()
    try:
        return _run_late(core, goal, late_ticks, refresh, ticks)
    finally:
        core.driver.shutdown()


def _run_late(core: DriverCore, goal: tuple, late_ticks: int, refresh: bool, ticks: int):
    eng = Engine()
    core.arm(now=0.0)
    sent: collections.deque = collections.deque(maxlen=late_ticks + 1)
    s = core.tick(None, 0.0)
    peak = 0.0
    for k in range(ticks):
        c = eng.step(decode_state(encode_state(s)))
        if not refresh:
            c = CommandMsg(seq=c.seq, arm=c.arm, hand=c.hand)
        sent.append(decode_command(encode_command(c)))
        if k == 5:
            eng.start(goal[0], {"params": goal[1]})
        s = core.tick(sent[0] if len(sent) > late_ticks else None, k * 0.002)
        if s.mode != Mode.ACTIVE:
            return s, peak
        peak = max(peak, abs(float(s.robot.arm.dq[6])))
    return s, peak


@pytest.mark.parametrize(("goal", "late_ticks"), [(CLOSE, 1), (CLOSE, 3), (MOVE, 2)])
def test_late_commands_shake_the_wrist_only_without_the_refresh(goal, late_ticks):
    s, _ = _late_loop(goal, late_ticks, refresh=False)
    assert s.mode == Mode.HOLD and "joint velocity: J" in s.reason, s.reason
    s, peak = _late_loop(goal, late_ticks, refresh=True)
    assert s.mode == Mode.ACTIVE, s.reason
    assert peak < 0.5, peak  # J7 [rad/s]


def test_bad_damping_fields_are_refused_by_the_decoder():
    good = CommandMsg(seq=1, arm=ArmCommand(tau=np.zeros(7)), hand=_hand(),
                      damping=np.ones(7), dq_ref=np.zeros(7))
    body = unpack(encode_command(good), "command")
    for arm, why in (
        ({"kd": [-1.0] * 7, "dq": [0.0] * 7}, "command.arm.kd: must be >= 0"),
        ({"kd": [1.0] * 3, "dq": [0.0] * 7}, "command.arm.kd: expected 7 numbers"),
        ({"kd": [1.0] * 7}, "command.arm.dq: missing"),
        ({"dq": [0.0] * 7}, "command.arm.kd: missing"),
        ({"kd": [1.0] * 7, "dq": [1e308] * 7}, "command.arm.dq: joint velocities beyond"),
        ({"kd": [1.0] * 7, "dq": [float("nan")] * 7}, "command.arm.dq[0]: must be finite"),
    ):
        bad = dict(body, arm={"tau": [0.0] * 7, **arm})
        with pytest.raises(MessageError, match=why.replace("[", r"\[").replace("+", r"\+")):
            decode_command(msgpack.packb(bad, use_bin_type=True))


def test_a_rearm_does_not_replay_the_stored_damped_command(core):
    """HOLD, then arm: nothing is refreshed until a command of the new period arrives
    (with the hold servo off, the sim's brake holds the arm meanwhile)."""
    import dataclasses

    core.config = dataclasses.replace(core.config, hold_servo=False)
    s = _armed(core)
    kd = np.full(7, 2.0)
    core.tick(CommandMsg(seq=s.seq, arm=ArmCommand(tau=np.full(7, 0.5)), hand=_hand(), damping=kd,
                         dq_ref=s.robot.arm.dq), 0.0)
    core.hold("test")
    s = core.tick(None, 0.0)
    assert s.mode == Mode.HOLD
    core.arm(now=0.0)
    before = np.array(core.driver.arm.tau_cmd)
    for _ in range(3):
        s = core.tick(None, 0.0)
        assert s.mode == Mode.ACTIVE
    np.testing.assert_array_equal(core.driver.arm.tau_cmd, before)  # not driven by the old command


def test_a_rearm_from_the_hold_servo_keeps_holding_not_the_stored_command(core):
    """HOLD by the joint servo, then arm: the hold servo carries the arm until a command
    of the new period arrives; the stored damped command is never replayed."""
    s = _armed(core)
    kd = np.full(7, 2.0)
    core.tick(CommandMsg(seq=s.seq, arm=ArmCommand(tau=np.full(7, 0.5)), hand=_hand(), damping=kd,
                         dq_ref=s.robot.arm.dq), 0.0)
    core.hold("test")
    s = core.tick(None, 0.0)
    assert s.mode == Mode.HOLD and core.holding
    core.arm(now=0.0)
    for _ in range(3):
        s = core.tick(None, 0.0)
        assert s.mode == Mode.ACTIVE
    assert core._last_arm is None and core.servo.active  # the hold's reference, not the old command
    assert not core.servo._ref.dq.any() and not core.servo._ref.ddq.any()
