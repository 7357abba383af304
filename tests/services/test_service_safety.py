"""The driver node's limits as pure functions, and its lifecycle over the real SimDriver."""

from __future__ import annotations

import math

import numpy as np
import pytest

from grasp_hal.hal.arm import WAM7_LIMITS, ArmCommand, ArmState
from grasp_hal.hal.driver import Lifecycle, RobotState, create_driver
from grasp_hal.hal.force_torque import Wrench
from grasp_hal.hal.hand import HandCommand, HandMode, HandState
from grasp_hal.hal.messages import CommandMsg, Mode
from grasp_hal.hal.strain import StrainReading
from grasp_hal.runtime.core_config import CoreConfig
from grasp_hal.runtime.driver_core import DriverCore
from grasp_hal.runtime.safety import (
    SafetyLimits,
    arm_violation,
    clamp_torque,
    force_violation,
    guard_hand,
)
from grasp_hal.services.replies import RequestError

LIMITS = SafetyLimits()
READY_Q = np.array([0.0, 0.7481, 0.0, 2.052, 0.0, 0.3415, 0.0])
ZERO7 = np.zeros(7)


def robot(
    q=READY_Q,
    dq=ZERO7,
    force=(0.0, 0.0, -10.9),
    strain=(2048, 2048, 2048),
    inner=(0.7, 0.7, 0.7),
) -> RobotState:
    return RobotState(
        t=0.0,
        arm=ArmState(q=q, dq=dq),
        hand=HandState(inner=np.array(inner), outer=np.array(inner) / 3, spread=1.0),
        strain=StrainReading(raw=strain),
        ft=Wrench(force=np.array(force), torque=np.zeros(3)),
    )


def test_torque_is_clamped_to_the_wam_limits_and_non_finite_is_refused():
    tau, clamped = clamp_torque(np.full(7, 1000.0), LIMITS)
    np.testing.assert_array_equal(tau, WAM7_LIMITS.torque)
    assert clamped
    tau, clamped = clamp_torque(np.ones(7), LIMITS)
    np.testing.assert_array_equal(tau, np.ones(7))
    assert not clamped
    for bad in (math.nan, math.inf, -math.inf):
        assert clamp_torque(np.array([0, 0, bad, 0, 0, 0, 0.0]), LIMITS) == (None, False)
    assert clamp_torque(np.ones(6), LIMITS) == (None, False)


def test_joint_speed_and_range_violations_name_the_joint():
    assert arm_violation(robot(), LIMITS) is None
    dq = np.zeros(7)
    dq[2] = -2.6
    assert arm_violation(robot(dq=dq), LIMITS) == (
        "joint velocity: J3 2.60 rad/s above the limit 2.50 rad/s"
    )
    q = READY_Q.copy()
    q[3] = 3.2  # upper 3.1 + more than the tolerance
    assert (
        arm_violation(robot(q=q), LIMITS)
        == "joint position: J4 3.200 rad outside [-0.90, 3.10] rad"
    )
    q[3] = 3.12  # inside the tolerance: only moving further out trips
    assert arm_violation(robot(q=q), LIMITS) is None
    dq = np.zeros(7)
    dq[3] = 0.1
    assert arm_violation(robot(q=q, dq=dq), LIMITS).startswith("joint position: J4")
    assert arm_violation(robot(q=q, dq=-dq), LIMITS) is None  # coming back in


def test_wrist_force_above_the_limit_holds():
    assert force_violation(robot(force=(0.0, 0.0, -79.0)), LIMITS) is None
    assert (
        force_violation(robot(force=(50.0, 0.0, 70.0)), LIMITS)
        == "wrist force 86.0 N above the limit 80 N"
    )
    assert force_violation(robot(force=(50.0, 0.0, 70.0)), SafetyLimits(force_limit=100)) is None


def test_a_finger_out_of_the_strain_range_stops_closing_but_may_open():
    closing = HandCommand(mode=(HandMode.POSITION,) * 4, value=np.array([2.0, 2.0, 2.0, 1.0]))
    guarded, note = guard_hand(closing, robot().hand, StrainReading((2900, 2048, 999)), LIMITS)
    assert guarded.mode == (
        HandMode.VELOCITY,
        HandMode.POSITION,
        HandMode.VELOCITY,
        HandMode.POSITION,
    )
    np.testing.assert_array_equal(guarded.value, [0.0, 2.0, 0.0, 1.0])
    assert note == (
        "strain F1 2900 outside 1000..2800: finger stopped; "
        "strain F3 999 outside 1000..2800: finger stopped"
    )
    opening = HandCommand(mode=(HandMode.VELOCITY,) * 4, value=np.array([-0.5, 0.5, 0.5, 0.0]))
    guarded, note = guard_hand(opening, robot().hand, StrainReading((2900, 2048, 2048)), LIMITS)
    assert guarded is opening and note == "strain F1 2900 outside 1000..2800: finger opening"
    unchanged, note = guard_hand(closing, robot().hand, StrainReading((2800, 1000, 2048)), LIMITS)
    assert unchanged is closing and note == ""
    # after a breakaway the motor is past the inner angle: a goal between the two opens the
    # distal link (it relieves the strain), so it is let through, not stopped
    broke = HandState(inner=np.array([1.5, 1.5, 1.5]), outer=np.array([0.84, 0.5, 0.5]), spread=1.0,
                      breakaway=(True, False, False))
    back = HandCommand(mode=(HandMode.POSITION,) * 4, value=np.array([1.6, 2.0, 2.0, 1.0]))
    guarded, note = guard_hand(back, broke, StrainReading((2900, 2048, 2048)), LIMITS)
    assert guarded is back and note == "strain F1 2900 outside 1000..2800: finger opening"


def test_safety_limits_are_checked():
    with pytest.raises(ValueError, match=r"^force_limit: expected newtons in \[1, 10000\], got nan"):
        SafetyLimits(force_limit=math.nan)
    with pytest.raises(ValueError, match=r"^max_damping: expected 7 gains \[N m s/rad\] each in \[0, \[100, "):
        SafetyLimits(max_damping=[200.0] * 7)
    assert SafetyLimits(max_damping=[1.0] * 7).max_damping.tolist() == [1.0] * 7
    with pytest.raises(ValueError, match=r"^strain_range"):
        SafetyLimits(strain_range=(3000, 2000))


# ----------------------------------------------------- lifecycle over the sim


@pytest.fixture
def core():
    d = create_driver("sim")
    d.configure()
    c = DriverCore(d, CoreConfig(clock="lockstep", control_period=0.002, watchdog=0.010))
    yield c
    d.shutdown()


def command(seq: int, tau=ZERO7, hand: HandCommand | None = None, **extra) -> CommandMsg:
    h = hand or HandCommand(mode=(HandMode.POSITION,) * 4, value=np.array([0.7, 0.7, 0.7, 1.047]))
    return CommandMsg(seq=seq, arm=ArmCommand(tau=tau), hand=h, extra=extra)


def test_arming_never_replays_a_stale_command(core):
    for _ in range(3):
        core.tick(None, 0.0)
    old = command(core.seq, tau=np.full(7, 5.0))  # answers an IDLE state
    core.arm(now=0.0)
    s = core.tick(old, 0.0)
    assert s.mode == Mode.ACTIVE and core.count.stale == 1
    assert core.driver.lifecycle is Lifecycle.INACTIVE  # the sim's brake still holds
    tau = np.zeros(7)
    tau[6] = 5.0  # J7's limit is 2.2 N m
    s = core.tick(command(s.seq, tau=tau), 0.0)
    assert core.driver.lifecycle is Lifecycle.ACTIVE
    np.testing.assert_array_equal(core.driver.arm.tau_cmd, [0, 0, 0, 0, 0, 0, 2.2])  # clamped
    assert s.cmd_seq == s.seq - 1 and s.clamped == 1


def test_lockstep_watchdog_counts_ticks_and_holds_until_rearmed(core):
    core.arm(now=0.0)
    s = core.tick(None, 0.0)
    s = core.tick(command(s.seq), 0.0)
    for _ in range(5):  # 5 ticks = 10 ms without a command: still ACTIVE
        s = core.tick(None, 100.0)  # wall time is irrelevant in lockstep
        assert s.mode == Mode.ACTIVE
    s = core.tick(None, 100.0)
    assert s.mode == Mode.HOLD and s.reason == "watchdog: no command for 12 ms"
    assert core.driver.lifecycle is Lifecycle.ACTIVE and core.holding  # the driver's hold servo
    s = core.tick(command(s.seq), 0.0)  # a command does not leave HOLD
    assert s.mode == Mode.HOLD
    assert core.arm(now=0.0)["mode"] == "active"


def test_realtime_watchdog_uses_the_wall_clock(core):
    core.config = CoreConfig(clock="realtime", control_period=0.002, watchdog=0.010)
    core.arm(now=1.0)
    s = core.tick(None, 1.001)
    s = core.tick(command(s.seq), 1.002)  # the first command (no latency modelled here)
    s = core.tick(None, 1.004)
    assert s.mode == Mode.ACTIVE and core.count.applied == 1
    s = core.tick(None, 1.010)
    assert s.mode == Mode.ACTIVE
    s = core.tick(None, 1.014)
    assert s.mode == Mode.HOLD and s.reason == "watchdog: no command for 12 ms"


def test_realtime_an_arm_waits_longer_for_its_first_command(core):
    """Until the first command nothing is commanded (the driver's own hold holds the arm),
    and a controller's first step of a goal may take tens of milliseconds."""
    from grasp_hal.runtime.core_config import FIRST_COMMAND_TIMEOUT

    core.config = CoreConfig(clock="realtime", control_period=0.002, watchdog=0.010)
    core.arm(now=1.0)
    s = core.tick(None, 1.05)
    assert s.mode == Mode.ACTIVE and core.driver.lifecycle is Lifecycle.INACTIVE
    s = core.tick(None, 1.0 + FIRST_COMMAND_TIMEOUT + 0.002)
    assert s.mode == Mode.HOLD and s.reason.startswith("watchdog: no command for 50")


def test_estop_latches_and_needs_a_release(core):
    core.arm(now=0.0)
    core.estop("e-stop: test")
    assert core.tick(None, 0.0).mode == Mode.ESTOP
    with pytest.raises(RequestError) as exc:
        core.arm()
    assert exc.value.code == "estop"
    with pytest.raises(RequestError, match="reset refused: e-stop latched"):
        core.reset_trial(object="hammer")
    assert core.hold("hold")["mode"] == "estop"  # a hold does not undo an e-stop
    assert core.release()["mode"] == "idle"
    assert core.arm(release=True)["mode"] == "active"


def test_a_refused_reset_changes_nothing(core):
    core.arm(now=0.0)
    with pytest.raises(RequestError, match="no_such_object"):
        core.reset_trial(object="no_such_object")
    assert core.mode == Mode.ACTIVE
    trial = core.reset_trial(object="hammer", seed=3)
    assert core.mode == Mode.IDLE and trial["object"] == "hammer"
    assert set(trial) >= {"true", "perceived", "surface", "spec"}


def test_a_device_read_failure_is_a_fault_and_rearm_is_refused_while_it_lasts(core):
    core.arm(now=0.0)
    core.driver.inject_fault("ft_nan", True)
    s = core.tick(None, 0.0)
    assert s.mode == Mode.FAULT and s.reason.startswith("read failed: ValueError")
    with pytest.raises(RequestError) as exc:
        core.arm()
    assert exc.value.code == "fault"
    core.driver.inject_fault("ft_nan", None)
    core.tick(None, 0.0)
    assert core.arm()["mode"] == "active"


def test_the_strain_guard_runs_on_every_tick(core):
    core.arm(now=0.0)
    s = core.tick(None, 0.0)
    close = HandCommand(
        mode=(HandMode.VELOCITY,) * 3 + (HandMode.POSITION,), value=np.array([1.0, 1.0, 1.0, 1.047])
    )
    s = core.tick(command(s.seq, hand=close), 0.0)
    core.driver.inject_fault("strain_saturated", 0)
    s = core.tick(command(s.seq, hand=close), 0.0)
    s = core.tick(command(s.seq, hand=close), 0.0)
    assert s.mode == Mode.ACTIVE and "strain F1 4095 outside 1000..2800: finger stopped" in s.reason
    f1 = s.robot.hand.inner[0]
    for _ in range(100):  # 0.2 s at 1 rad/s
        s = core.tick(command(s.seq, hand=close), 0.0)
    assert abs(s.robot.hand.inner[0] - f1) < 0.03  # F1 stopped (its servo lag only)
    assert s.robot.hand.inner[1] > f1 + 0.08  # F2 kept closing
