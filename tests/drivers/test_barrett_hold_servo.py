"""The Barrett driver's HOLD keeps the pucks in torque mode: the driver's runtime
servos the latched posture and the safety module stays ACTIVE, so the arm resumes
after a re-arm with no one at the pendant (no emulated attendant here)."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from grasp_hal.drivers.barrett.emulated import EmulatedBarrettDriver
from grasp_hal.hal.arm import ArmCommand
from grasp_hal.hal.driver import Lifecycle, create_driver
from grasp_hal.hal.hand import HandCommand
from grasp_hal.hal.messages import CommandMsg, Mode
from grasp_hal.runtime.core_config import CoreConfig
from grasp_hal.runtime.driver_core import DriverCore
from grasp_hal.sim_driver.wam_emulator.pucks import SafetyMode


@pytest.fixture
def core() -> Iterator[DriverCore]:
    d = create_driver("barrett", can_bus="emulator")
    assert isinstance(d, EmulatedBarrettDriver)
    d.configure()
    yield DriverCore(d, CoreConfig(clock="lockstep", control_period=d.control_period))
    d.shutdown()


def _command(core: DriverCore, seq: int) -> CommandMsg:
    r = core.last_robot
    core.servo.model.update(r.arm.q, r.arm.dq, r.hand)
    return CommandMsg(seq=seq, arm=ArmCommand(tau=core.servo.model.bias() - 2.0 * np.asarray(r.arm.dq)),
                      hand=HandCommand.hold(r.hand))


def test_hold_keeps_the_pucks_in_torque_mode_and_a_rearm_resumes_without_the_pendant(core: DriverCore) -> None:
    world = core.driver.bus.raw.emulator  # type: ignore[attr-defined]
    core.tick(None, 0.0)
    core.arm()
    s = core.tick(None, 0.0)
    core.tick(_command(core, s.seq), 0.0)  # the first command: the driver activates
    world.shift_activate()  # the person at the pendant, once, at the start
    for _ in range(50):
        s = core.tick(_command(core, s.seq), 0.0)
    assert core.mode == Mode.ACTIVE and world.safety.mode is SafetyMode.ACTIVE
    for _ in range(10):  # the controller goes silent
        s = core.tick(None, 0.0)
    assert core.mode == Mode.HOLD and core.holding
    latched = np.array(core.last_robot.arm.q)
    for _ in range(250):  # half a second held
        s = core.tick(None, 0.0)
    assert world.safety.mode is SafetyMode.ACTIVE and core.driver.lifecycle is Lifecycle.ACTIVE
    assert np.abs(np.array(core.last_robot.arm.q) - latched).max() < 0.005
    core.arm()  # no Shift+Activate this time
    for _ in range(20):
        s = core.tick(_command(core, s.seq), 0.0)
    assert core.mode == Mode.ACTIVE and world.safety.mode is SafetyMode.ACTIVE
    assert not core.servo.active and core.count.applied > 50
