"""HOLD keeps the arm in torque mode: the driver's joint servo holds the posture
latched on entering it (the robot model's gravity, the WAM's hold gains), the HAL
driver stays active, so a re-arm needs no one at the pendant; ESTOP and FAULT, and
a hold servo switched off, use the HAL driver's own hold."""

from __future__ import annotations

import numpy as np

from grasp_hal.hal.arm import ArmCommand
from grasp_hal.hal.driver import Lifecycle
from grasp_hal.hal.hand import HandCommand
from grasp_hal.hal.messages import CommandMsg, Mode
from grasp_hal.runtime.driver_core import DriverCore
from grasp_hal.services.loopback import core_config
from grasp_hal.sim_driver.driver import SimDriver


def _core(hold_servo: bool = True) -> DriverCore:
    d = SimDriver(object="hammer")
    d.configure()
    config = core_config(d.control_period)
    if not hold_servo:
        import dataclasses

        config = dataclasses.replace(config, hold_servo=False)
    return DriverCore(d, config)


def _gravity_cmd(core: DriverCore, seq: int) -> CommandMsg:
    r = core.last_robot
    core.servo.model.update(r.arm.q, r.arm.dq, r.hand)
    tau = core.servo.model.bias() - 5.0 * np.asarray(r.arm.dq)
    return CommandMsg(seq=seq, arm=ArmCommand(tau=tau), hand=HandCommand.hold(r.hand))


def _active(core: DriverCore, ticks: int = 100) -> None:
    """Armed and commanded (gravity compensation, damping) for `ticks` periods."""
    core.tick(None, 0.0)
    core.arm()
    for _ in range(ticks):
        need = core.needed_seq()
        core.tick([_gravity_cmd(core, need)] if need >= core.arm_seq else None, 0.0)
    assert core.mode == Mode.ACTIVE and core.driver.lifecycle is Lifecycle.ACTIVE


def _silent_until_hold(core: DriverCore) -> np.ndarray:
    for _ in range(20):
        core.tick(None, 0.0)
        if core.mode != Mode.ACTIVE:
            break
    assert core.mode == Mode.HOLD and core.reason.startswith("watchdog"), core.reason
    return np.array(core.last_robot.arm.q)


def test_hold_servos_the_latched_posture_with_the_hal_driver_still_active() -> None:
    core = _core()
    _active(core)
    latched = _silent_until_hold(core)
    assert core.holding and core.driver.lifecycle is Lifecycle.ACTIVE
    worst = 0.0
    for _ in range(1000):  # 2 s
        core.tick(None, 0.0)
        worst = max(worst, float(np.abs(np.array(core.last_robot.arm.q) - latched).max()))
    assert core.mode == Mode.HOLD and core.holding
    assert worst < 0.01, worst  # rad: the arm was still settling from its last command
    final = float(np.abs(np.array(core.last_robot.arm.q) - latched).max())
    assert final < 0.001, final  # and comes back to the posture under gravity (the hand's weight included)
    assert core.status()["holding"] is True


def test_a_rearm_from_hold_keeps_the_arm_held_until_a_fresh_command_replaces_the_hold() -> None:
    core = _core()
    _active(core)
    latched = _silent_until_hold(core)
    core.arm()
    assert core.mode == Mode.ACTIVE and core.driver.lifecycle is Lifecycle.ACTIVE  # never idled
    assert core.servo.active and not core.holding
    for _ in range(3):  # within the watchdog, no command yet: still servoed at the latched posture
        core.tick(None, 0.0)
    assert np.abs(np.array(core.last_robot.arm.q) - latched).max() < 0.002
    for _ in range(20):
        need = core.needed_seq()
        core.tick([_gravity_cmd(core, need)] if need >= core.arm_seq else None, 0.0)
    assert core.mode == Mode.ACTIVE and not core.servo.active  # a torque command replaced the hold
    assert core.count.applied > 0


def test_an_estop_from_hold_and_a_hold_servo_switched_off_use_the_drivers_own_hold() -> None:
    core = _core()
    _active(core)
    _silent_until_hold(core)
    core.estop("test")
    assert core.mode == Mode.ESTOP and not core.holding and not core.servo.active
    assert core.driver.lifecycle is not Lifecycle.ACTIVE
    off = _core(hold_servo=False)
    _active(off)
    _silent_until_hold(off)
    assert not off.holding and off.driver.lifecycle is not Lifecycle.ACTIVE
