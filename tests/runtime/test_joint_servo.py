"""The driver's joint servo and the controller at its own rate, in one process.

The servo's torque is the computed torque of the robot's model on the reference
carried forward in time; a late reference stops being carried forward; the core
publishes every n-th state from the arm on, carries the arm between commands
without counting the ticks missed, clamps the gains and holds past the watchdog.
"""

from __future__ import annotations

import numpy as np
import pytest

from grasp_hal.control.engine import HOLD_KD, HOLD_KP
from grasp_hal.hal.arm import ArmCommand
from grasp_hal.hal.errors import MessageError
from grasp_hal.hal.hand import HandCommand
from grasp_hal.hal.messages import CommandMsg, JointReference, Mode, decode_command, encode_command
from grasp_hal.robot_model.dynamics import RobotModel
from grasp_hal.runtime.core_config import state_every
from grasp_hal.runtime.driver_core import DriverCore
from grasp_hal.runtime.joint_servo import JointServo
from grasp_hal.services.loopback import core_config
from grasp_hal.sim_driver.driver import SimDriver

Q = np.array([0.1, 0.7, -0.2, 2.0, 0.3, 0.4, -0.5])
Z = np.zeros(7)


def _ref(q=Q, dq=Z, ddq=Z, kp=Z, kd=None) -> JointReference:
    return JointReference(q=np.asarray(q, float), dq=np.asarray(dq, float), ddq=np.asarray(ddq, float),
                          kp=np.asarray(kp, float), kd=np.full(7, 2.0) if kd is None else np.asarray(kd, float))


def _core(rate: float | None) -> DriverCore:
    d = SimDriver(object="hammer")
    d.configure()
    return DriverCore(d, core_config(d.control_period, controller_rate=rate))


def test_the_servo_torque_is_the_models_computed_torque_on_the_reference_carried_forward():
    core = _core(None)
    robot = core.driver.read()
    servo = JointServo(0.002, max_extrapolation=0.02)
    dq, ddq = np.linspace(-0.2, 0.3, 7), np.linspace(0.5, -1.0, 7)
    kp, kd = np.full(7, 5.0), np.full(7, 3.0)
    ff = np.linspace(0.1, 0.7, 7)
    servo.set(_ref(q=robot.arm.q, dq=dq, ddq=ddq, kp=kp, kd=kd), ff, seq=10)
    model = RobotModel()
    for ticks in (0, 3, 7):
        t = ticks * 0.002
        q_r = robot.arm.q + dq * t + 0.5 * ddq * t * t
        dq_r = dq + ddq * t
        model.update(robot.arm.q, robot.arm.dq, robot.hand)
        want = ff + model.mass_matrix() @ ddq + model.bias() + kp * (q_r - robot.arm.q) + kd * (dq_r - robot.arm.dq)
        np.testing.assert_allclose(servo.torque(robot, 10 + ticks), want, rtol=1e-9, atol=1e-9)


def test_a_late_reference_is_held_where_it_was_at_the_bound_and_the_arm_braked():
    core = _core(None)
    robot = core.driver.read()
    servo = JointServo(0.002, max_extrapolation=0.004)
    dq, kp, kd = np.full(7, 0.5), np.full(7, 5.0), np.full(7, 3.0)
    servo.set(_ref(q=robot.arm.q, dq=dq, kp=kp, kd=kd), Z, seq=0)
    model = RobotModel()
    model.update(robot.arm.q, robot.arm.dq, robot.hand)
    held = model.bias() + kp * (robot.arm.q + dq * 0.004 - robot.arm.q) - kd * robot.arm.dq
    np.testing.assert_allclose(servo.torque(robot, 5), held, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(servo.torque(robot, 50), held, rtol=1e-12, atol=1e-12)  # not carried on


def test_the_controller_rate_must_divide_the_drivers():
    assert state_every(None, 0.002) == 1 and state_every(100.0, 0.002) == 5 and state_every(250, 0.002) == 2
    with pytest.raises(ValueError, match="controller_rate: 300 Hz, expected the driver's 500 Hz divided by"):
        state_every(300.0, 0.002)


def _hand(core: DriverCore) -> HandCommand:
    return HandCommand.hold(core.last_robot.hand)


def _servo_cmd(seq: int, q: np.ndarray, kp=None, kd=None, hand: HandCommand | None = None) -> CommandMsg:
    return CommandMsg(seq=seq, arm=ArmCommand(tau=Z), hand=hand,
                      servo=_ref(q=q, kp=np.full(7, 50.0) if kp is None else kp, kd=kd))


def test_states_every_nth_period_from_the_arm_the_servo_between_and_hold_past_the_watchdog():
    core = _core(100.0)  # every 5th period; watchdog 18 ms = 9 periods
    for _ in range(3):  # an IDLE while before the arm (frozen, lockstep)
        core.tick(None, 0.0)
    core.arm()
    armed = core.arm_seq
    here = np.array(core.last_robot.arm.q)  # hold the posture the arm has
    published = []
    for _ in range(40):
        cmds = []
        need = core.needed_seq()
        if need >= armed and need > core.cmd_seq:
            cmds = [_servo_cmd(need, here, kp=HOLD_KP, kd=HOLD_KD, hand=_hand(core))]
        s = core.tick(cmds, 0.0)
        if core.publishes(s.seq):
            published.append(s.seq)
    assert published[0] == armed and np.all(np.diff(published) == 5), published
    assert core.mode == Mode.ACTIVE and core.count.missed == 0, core.status()
    assert core.count.applied == sum(p + 1 <= core.seq for p in published)  # each one due by now
    assert core.servo.active and core.driver.lifecycle.value == "active"
    assert np.abs(np.array(core.last_robot.arm.q) - here).max() < 1e-3  # held where it was
    # the controller goes silent: the servo carries the arm, then the watchdog holds
    for _ in range(12):
        core.tick(None, 0.0)
        if core.mode != Mode.ACTIVE:
            break
    assert core.mode == Mode.HOLD and core.reason.startswith("watchdog"), core.reason
    assert core.holding and not core.servo._ref.dq.any()  # the hold servo at the latched posture


def test_servo_gains_beyond_the_limits_are_clamped():
    core = _core(100.0)
    core.tick(None, 0.0)
    core.arm()
    s = core.tick(None, 0.0)
    huge = np.full(7, 1e6)
    core.tick([_servo_cmd(s.seq, np.array(s.robot.arm.q), kp=huge, kd=huge, hand=_hand(core))], 0.0)
    core.tick(None, 0.0)  # it acts one period (the latency) after its state
    assert core.count.applied == 1 and core.count.clamped == 1
    ref = core.servo._ref
    assert np.array_equal(ref.kp, core.config.limits.max_stiffness)
    assert np.array_equal(ref.kd, core.config.limits.max_damping)


def test_a_joint_reference_crosses_the_wire_and_a_bad_one_is_named():
    core = _core(None)
    cmd = CommandMsg(seq=7, arm=ArmCommand(tau=np.full(7, 0.5)), hand=_hand(core),
                     servo=_ref(dq=np.full(7, 0.1), ddq=np.full(7, -0.2), kp=np.full(7, 3.0)))
    back = decode_command(encode_command(cmd))
    for k in ("q", "dq", "ddq", "kp", "kd"):
        assert np.array_equal(getattr(back.servo, k), getattr(cmd.servo, k)), k
    assert np.array_equal(back.arm.tau, cmd.arm.tau) and back.damping is None

    import msgpack

    good = msgpack.unpackb(encode_command(cmd))
    for path, value, message in (
        (("kp",), [-1.0] * 7, "command.arm.servo.kp: must be >= 0"),
        (("ddq",), [1e3] * 7, "command.arm.servo.ddq: accelerations beyond"),
        (("dq",), [1.0] * 6, "command.arm.servo.dq: expected 7 numbers, got 6"),
        (("q",), None, "command.arm.servo.q: missing"),
    ):
        bad = msgpack.unpackb(encode_command(cmd))
        if value is None:
            del bad["arm"]["servo"][path[0]]
        else:
            bad["arm"]["servo"][path[0]] = value
        with pytest.raises(MessageError, match=message.replace("(", r"\(")):
            decode_command(msgpack.packb(bad))
    both = dict(good, arm=dict(good["arm"], kd=[1.0] * 7, dq=[0.0] * 7))
    with pytest.raises(MessageError, match="command.arm: a servo reference carries its own kd"):
        decode_command(msgpack.packb(both))
