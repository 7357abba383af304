"""BarrettDriver over a fake CAN bus (conftest.FakeBarrettBus): lifecycle, gating, clamping."""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from grasp_hal.drivers.barrett import conversions as cv
from grasp_hal.drivers.barrett import protocol as pr
from grasp_hal.drivers.barrett.can_bus import PythonCanBus
from grasp_hal.drivers.barrett.driver import BarrettDriver
from grasp_hal.drivers.barrett.errors import BusTimeoutError, SafetyInterlockError
from grasp_hal.drivers.barrett.pucks import PuckBus, position_key
from grasp_hal.drivers.barrett.safety import SafetyMode
from grasp_hal.hal.arm import WAM7_HOME, WAM7_LIMITS, ArmCommand
from grasp_hal.hal.driver import Lifecycle, create_driver
from grasp_hal.hal.errors import ConfigurationError, NotActiveError
from grasp_hal.hal.hand import FingerStatus, HandCommand, HandMode

M = pr.MotorProp
S = pr.SafetyProp
MakeDriver = Callable[..., BarrettDriver]


def run(driver: BarrettDriver, clock, cycles: int) -> None:
    for _ in range(cycles):
        clock.advance(driver.control_period)
        driver.cycle()


def flush_hand(driver: BarrettDriver, clock) -> None:
    """Cycle until the hand's queued writes are all on the bus (a few per cycle)."""
    for _ in range(1000):
        if driver.hand.pending_writes == 0:
            return
        run(driver, clock, 1)
    raise AssertionError("hand writes never went out")


def one_full_poll(driver: BarrettDriver) -> int:
    return driver.config.hand_every * driver.config.safety_every


def hand_cmd(mode: HandMode, *values: float, **kw) -> HandCommand:
    return HandCommand(mode=(mode,) * 4, value=np.array(values, dtype=float), **kw)


# ------------------------------------------------------------ no bus at all


def test_nonexistent_interface_fails_configure_fast_naming_it_and_the_setting() -> None:
    start = time.monotonic()
    driver = create_driver("barrett", can_interface="nonexistent0")
    assert isinstance(driver, BarrettDriver)
    with pytest.raises(ConfigurationError) as e:
        driver.configure()
    assert time.monotonic() - start < 1.0
    msg = str(e.value)
    assert "nonexistent0" in msg and "can_interface" in msg
    assert "/sys/class/net/nonexistent0" in msg
    assert driver.lifecycle is Lifecycle.UNCONFIGURED


def test_interface_from_the_environment_is_named_in_the_error(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setenv("GRASP_HAL_CAN_INTERFACE", "nonexistent1")
    driver = create_driver("barrett")
    assert driver.config.can_interface == "nonexistent1"  # type: ignore[attr-defined]
    with pytest.raises(ConfigurationError, match="nonexistent1.*GRASP_HAL_CAN_INTERFACE"):
        driver.configure()


@pytest.mark.skipif(not Path("/sys/class/net/lo").exists(), reason="no loopback interface")
def test_a_non_can_interface_is_refused() -> None:
    with pytest.raises(ConfigurationError, match="'lo' exists but is not a CAN interface"):
        create_driver("barrett", can_interface="lo").configure()


# ------------------------------------------------------------------ config


@pytest.mark.parametrize(
    ("config", "names"),
    [
        ({"control_period": 0}, ["control_period=0", "[0.0005, 0.02]"]),
        ({"control_period": "fast"}, ["control_period='fast'", "a number"]),
        ({"control_period": True}, ["control_period=True"]),
        ({"reply_timeout": 0.01}, ["reply_timeout=0.01", "0.002"]),
        ({"can_interface": ""}, ["can_interface=''"]),
        ({"can_interface": 0}, ["can_interface=0"]),
        ({"can_interface": "can0; rm -rf"}, ["can_interface='can0; rm -rf'", "at most 15"]),
        ({"zero_at_home": "yes"}, ["zero_at_home='yes'", "true or false"]),
        ({"home": [0.0] * 6}, ["home=", "7 joint angles"]),
        ({"hand_tstop_ms": 2.5}, ["hand_tstop_ms=2.5", "an integer"]),
        ({"can_iface": "can0"}, ["can_iface", "allowed", "can_interface", "control_period"]),
    ],
)
def test_bad_config_names_field_value_and_what_is_allowed(
    config: dict[str, object], names: list[str]
) -> None:
    with pytest.raises(ConfigurationError) as e:
        BarrettDriver(**config)
    for part in names:
        assert part in str(e.value)


# --------------------------------------------------------------- configure


def test_configure_reads_every_device(make_driver: MakeDriver, fake_bus, clock) -> None:
    q = np.array([0.3, -1.0, 0.5, 2.0, -0.4, 0.6, -1.2])
    fake_bus.set_joint_positions(q)
    fake_bus.ft_force = (256, -512, 1280)
    fake_bus.ft_torque = (4096, 0, -2048)
    for n, sg in zip(pr.HAND_NODES, (2100, 1990, 2500, 0), strict=True):
        fake_bus.props[n][M.SG] = sg
    fake_bus.props[11][M.P] = round(cv.hand_angle_to_counts(1.2, 0))
    fake_bus.props[14][M.P] = round(cv.hand_angle_to_counts(0.5, 3))
    d = make_driver()
    d.configure()
    assert d.lifecycle is Lifecycle.INACTIVE
    state = d.read()
    np.testing.assert_allclose(state.arm.q, q, atol=2e-4)
    np.testing.assert_allclose(state.ft.force, [1.0, -2.0, 5.0])
    np.testing.assert_allclose(state.ft.torque, [1.0, 0.0, -0.5])
    assert state.strain.raw == (2100, 1990, 2500)
    assert state.hand.inner[0] == pytest.approx(1.2, abs=1e-4)
    assert state.hand.outer[0] == pytest.approx(0.4, abs=1e-4)
    assert state.hand.spread == pytest.approx(0.5, abs=1e-4)
    assert d.safety_mode is SafetyMode.IDLE
    assert fake_bus.tares == 1  # libbarrett tares the F/T on start
    assert d.puck_info[3]["IPNM"] == fake_bus.props[3][M.IPNM]


def test_unreachable_safety_module_is_named(make_driver: MakeDriver, fake_bus) -> None:
    fake_bus.silent = {pr.SAFETY_NODE}
    with pytest.raises(ConfigurationError, match=r"safety module \(CAN node 10\) did not answer"):
        make_driver().configure()


@pytest.mark.parametrize(
    ("node", "name"),
    [(3, "arm puck J3 (CAN node 3)"), (8, "F/T sensor (CAN node 8)"), (13, "hand puck F3")],
)
def test_a_silent_puck_is_named(make_driver: MakeDriver, fake_bus, node: int, name: str) -> None:
    fake_bus.silent = {node}
    with pytest.raises(ConfigurationError) as e:
        make_driver().configure()
    assert name in str(e.value)


def test_estop_at_configure_is_a_persons_job(make_driver: MakeDriver, fake_bus) -> None:
    fake_bus.props[pr.SAFETY_NODE][S.MODE] = SafetyMode.ESTOP
    with pytest.raises(SafetyInterlockError) as e:
        make_driver().configure()
    assert isinstance(e.value, ConfigurationError)
    assert "ESTOP -> IDLE" in str(e.value) and "Shift+Idle on the pendant" in str(e.value)
    assert fake_bus.safety_requests == []  # and the driver did not try it


def test_sleeping_pucks_are_woken(make_driver: MakeDriver, fake_bus) -> None:
    fake_bus.props[5][M.STAT] = pr.PuckStatus.RESET
    fake_bus.props[12][M.STAT] = pr.PuckStatus.RESET
    make_driver().configure()
    assert fake_bus.sets_to(5, M.STAT) == [pr.PuckStatus.READY]
    assert fake_bus.sets_to(12, M.STAT) == [pr.PuckStatus.READY]
    assert fake_bus.sets_to(4, M.STAT) == []


def test_a_puck_that_will_not_wake_is_named(make_driver: MakeDriver, fake_bus) -> None:
    fake_bus.props[6][M.STAT] = pr.PuckStatus.RESET
    fake_bus.wakeable = False
    with pytest.raises(ConfigurationError, match=r"failed to wake arm puck J6 \(CAN node 6\)"):
        make_driver().configure()


def test_old_firmware_and_missing_strain_gauge_are_refused(
    make_driver: MakeDriver, fake_bus
) -> None:
    fake_bus.props[2][M.VERS] = 120
    with pytest.raises(ConfigurationError, match=r"J2 \(CAN node 2\) firmware VERS=120"):
        make_driver().configure()
    fake_bus.props[2][M.VERS] = 200
    fake_bus.props[12][M.ROLE] = pr.ROLE_BHAND
    with pytest.raises(ConfigurationError, match="F2 .* no fingertip strain gauge"):
        make_driver().configure()


def test_an_unzeroed_wam_needs_zero_at_home(make_driver: MakeDriver, fake_bus) -> None:
    fake_bus.props[pr.SAFETY_NODE][S.ZERO] = 0
    with pytest.raises(ConfigurationError, match="not zeroed.*zero_at_home=True"):
        make_driver().configure()
    assert fake_bus.sets_to(1, M.P) == []  # nothing was redefined

    d = make_driver(zero_at_home=True)
    d.configure()
    expected = np.floor(cv.joint_positions_to_motor_counts(WAM7_HOME)).astype(int)
    assert [fake_bus.sets_to(n, M.P)[-1] for n in pr.ARM_NODES] == expected.tolist()
    assert fake_bus.sets_to(pr.SAFETY_NODE, S.IFAULT) == [8]
    assert fake_bus.props[pr.SAFETY_NODE][S.ZERO] == 1
    np.testing.assert_allclose(d.read().arm.q, WAM7_HOME, atol=1e-3)


def test_a_failed_configure_can_be_retried(make_driver: MakeDriver, fake_bus) -> None:
    fake_bus.silent = {7}
    d = make_driver()
    with pytest.raises(ConfigurationError):
        d.configure()
    assert d.lifecycle is Lifecycle.UNCONFIGURED
    fake_bus.silent = set()
    d.configure()
    assert d.lifecycle is Lifecycle.INACTIVE


# ------------------------------------------------------- commands and gating


def test_commands_are_refused_unless_active(configured: BarrettDriver, fake_bus, clock) -> None:
    zero = ArmCommand(tau=np.zeros(7))
    hold = hand_cmd(HandMode.POSITION, 0.5, 0.5, 0.5, 0.5)
    with pytest.raises(NotActiveError, match="arm"):
        configured.arm.command_torque(zero)
    with pytest.raises(NotActiveError, match="hand"):
        configured.hand.command(hold)
    with pytest.raises(NotActiveError, match="hand"):
        configured.hand.initialize()  # type: ignore[attr-defined]
    run(configured, clock, 4)
    assert fake_bus.torque_frames() == []  # an inactive driver sends no torques

    fake_bus.props[pr.SAFETY_NODE][S.MODE] = SafetyMode.ACTIVE
    configured.activate()
    configured.arm.command_torque(zero)
    configured.hand.command(hold)
    configured.deactivate()
    with pytest.raises(NotActiveError):
        configured.arm.command_torque(zero)


def test_cycle_before_configure_is_refused(make_driver: MakeDriver) -> None:
    d = make_driver()
    with pytest.raises(NotActiveError, match="configure it first"):
        d.cycle()


def test_arm_torques_are_clamped_to_the_limits(active: BarrettDriver, fake_bus, clock) -> None:
    tau = np.array([500.0, 0, 0, -100.0, 0, 0, 9.0])
    applied = active.arm.command_torque(ArmCommand(tau=tau))
    lim = WAM7_LIMITS.torque
    np.testing.assert_allclose(applied.tau, [lim[0], 0, 0, -lim[3], 0, 0, lim[6]])
    assert active.arm.read_state().tau.tolist() == applied.tau.tolist()
    run(active, clock, 1)
    ipnm = [fake_bus.props[n][M.IPNM] for n in pr.ARM_NODES]
    expected = np.floor(cv.joint_torques_to_puck_torques(applied.tau, ipnm)).astype(int)
    assert [fake_bus.torques[n] for n in pr.ARM_NODES] == expected.tolist()
    # J1: -82.1 / 42 N m at the motor
    assert fake_bus.torques[1] == math.floor(-lim[0] / 42 * ipnm[0])
    ids = [f.can_id for f in fake_bus.torque_frames()[-2:]]
    assert ids == [0x401, 0x402]  # group-broadcast: pucks 1-4, then 5-7


def test_a_saturating_puck_scales_its_differential_down(
    active: BarrettDriver, fake_bus, clock
) -> None:
    tau = np.array([0.0, 109.5, 65.2, 0.0, 0.0, 0.0, 0.0])  # motor 3 wants ~10,500 units
    applied = active.arm.command_torque(ArmCommand(tau=tau))
    run(active, clock, 1)
    assert abs(fake_bus.torques[3]) in (8190, 8191)
    ratio = applied.tau[1:3] / tau[1:3]
    assert ratio[0] == pytest.approx(ratio[1]) and 0.5 < ratio[0] < 1.0
    assert np.all(np.abs(applied.tau) <= WAM7_LIMITS.torque)


def test_hand_commands_are_clamped_to_the_ranges(active: BarrettDriver, fake_bus, clock) -> None:
    cmd = hand_cmd(
        HandMode.POSITION, 3.0, -1.0, 1.0, 4.0, max_velocity=np.array([9.0, 1.0, 9.0, 9.0])
    )
    applied = active.hand.command(cmd)
    np.testing.assert_allclose(applied.value, [2.4, 0.0, 1.0, math.pi])
    np.testing.assert_allclose(applied.max_velocity, [2.5, 1.0, 2.5, 4.3])
    flush_hand(active, clock)
    assert fake_bus.sets_to(11, M.E)[-1] == round(cv.hand_angle_to_counts(2.4, 0))
    assert fake_bus.sets_to(14, M.E)[-1] == round(cv.hand_angle_to_counts(math.pi, 3))
    assert fake_bus.props[11][M.MODE] == pr.MotorMode.TRAPEZOIDAL
    assert fake_bus.sets_to(12, M.MV)[-1] == round(cv.hand_velocity_to_puck(1.0, 1))

    v = active.hand.command(hand_cmd(HandMode.VELOCITY, 10.0, -10.0, 0.5, 10.0))
    np.testing.assert_allclose(v.value, [2.5, -2.5, 0.5, 4.3])
    t = active.hand.command(
        hand_cmd(HandMode.TORQUE, 5.0, -5.0, 0.3, 5.0, max_torque=np.array([1.8, 1.0, 1.8, 1.0]))
    )
    np.testing.assert_allclose(t.value, [1.8, -1.0, 0.3, 1.0])
    flush_hand(active, clock)
    ipnm = fake_bus.props[11][M.IPNM]
    assert fake_bus.sets_to(11, M.T)[-1] == round(cv.hand_torque_to_puck(1.8, 0, ipnm))
    assert fake_bus.props[14][M.MODE] == pr.MotorMode.TORQUE


def test_activation_resets_commands_to_the_measured_state(
    active: BarrettDriver, fake_bus, clock
) -> None:
    active.arm.command_torque(ArmCommand(tau=np.full(7, 2.0)))
    run(active, clock, 1)
    assert any(fake_bus.torques.values())
    active.deactivate()
    assert set(fake_bus.torques.values()) == {0}  # deactivating zeroes them at once
    fake_bus.props[11][M.P] = round(cv.hand_angle_to_counts(0.8, 0))  # finger moved meanwhile
    run(active, clock, one_full_poll(active))
    fake_bus.props[pr.SAFETY_NODE][S.MODE] = SafetyMode.ACTIVE
    active.activate()
    assert active.arm.read_state().tau.tolist() == [0.0] * 7
    flush_hand(active, clock)
    assert set(fake_bus.torques.values()) == {0}
    assert fake_bus.sets_to(11, M.E)[-1] == round(cv.hand_angle_to_counts(0.8, 0))  # holds there


def test_deactivate_asks_the_safety_module_for_idle(active: BarrettDriver, fake_bus) -> None:
    active.deactivate()
    assert fake_bus.safety_requests[-1] == (SafetyMode.ACTIVE, SafetyMode.IDLE)
    assert fake_bus.props[pr.SAFETY_NODE][S.MODE] == SafetyMode.IDLE


# ------------------------------------------------------------------ safety


def test_software_may_not_activate_the_safety_module(configured: BarrettDriver, fake_bus) -> None:
    with pytest.raises(SafetyInterlockError, match=r"IDLE -> ACTIVE.*Shift\+Activate"):
        configured.set_safety_mode(SafetyMode.ACTIVE)  # type: ignore[attr-defined]
    fake_bus.props[pr.SAFETY_NODE][S.MODE] = SafetyMode.ESTOP
    with pytest.raises(SafetyInterlockError, match=r"ESTOP -> IDLE.*Shift\+Idle"):
        configured.set_safety_mode(SafetyMode.IDLE)  # type: ignore[attr-defined]
    assert fake_bus.safety_requests == []


def test_software_may_idle_and_estop(active: BarrettDriver, fake_bus) -> None:
    active.set_safety_mode(SafetyMode.IDLE)  # type: ignore[attr-defined]
    assert fake_bus.props[pr.SAFETY_NODE][S.MODE] == SafetyMode.IDLE
    active.set_safety_mode(SafetyMode.ESTOP)  # type: ignore[attr-defined]
    assert fake_bus.props[pr.SAFETY_NODE][S.MODE] == SafetyMode.ESTOP
    assert active.lifecycle is Lifecycle.INACTIVE and active.fault == "software E-stop"


def test_activate_refuses_an_estopped_wam_but_allows_idle(
    configured: BarrettDriver, fake_bus
) -> None:
    fake_bus.props[pr.SAFETY_NODE][S.MODE] = SafetyMode.ESTOP
    with pytest.raises(SafetyInterlockError, match="ESTOP.*pendant"):
        configured.activate()
    assert configured.lifecycle is Lifecycle.INACTIVE
    # IDLE: torques stream already, and take effect when a person presses Shift+Activate
    fake_bus.props[pr.SAFETY_NODE][S.MODE] = SafetyMode.IDLE
    configured.activate()
    assert configured.lifecycle is Lifecycle.ACTIVE
    assert configured.safety_mode is SafetyMode.IDLE


def test_an_estop_while_active_deactivates(active: BarrettDriver, fake_bus, clock) -> None:
    fake_bus.props[pr.SAFETY_NODE][S.MODE] = SafetyMode.ESTOP
    run(active, clock, one_full_poll(active))
    assert active.lifecycle is Lifecycle.INACTIVE
    assert "ESTOP" in active.fault
    with pytest.raises(NotActiveError):
        active.arm.command_torque(ArmCommand(tau=np.zeros(7)))
    assert fake_bus.safety_requests == []  # no attempt to leave ESTOP


def test_a_silent_puck_stops_the_cycle(active: BarrettDriver, fake_bus, clock) -> None:
    run(active, clock, 3)
    fake_bus.silent = {5}
    with pytest.raises(BusTimeoutError, match=r"arm puck J5 \(CAN node 5\) silent"):
        run(active, clock, 200)
    assert active.lifecycle is Lifecycle.INACTIVE
    assert "J5" in active.fault


# ----------------------------------------------------------------- sensors


def test_ft_and_strain_follow_the_bus(configured: BarrettDriver, fake_bus, clock) -> None:
    fake_bus.ft_force = cv.ft_force_to_raw([0.5, 0.0, -6.0])
    fake_bus.props[13][M.SG] = 2600
    run(configured, clock, one_full_poll(configured))
    np.testing.assert_allclose(configured.ft.read().force, [0.5, 0.0, -6.0])
    assert configured.strain.read().raw[2] == 2600

    configured.ft.tare()
    assert fake_bus.sets_to(pr.FT_NODE, pr.FtProp.FT)[-1] == 0
    assert configured.ft.read().force.tolist() == [0.0, 0.0, 0.0]

    fake_bus.props[13][M.SG] = 5000  # not a 12-bit count: dropped, counted
    run(configured, clock, one_full_poll(configured))
    assert configured.strain.read().raw[2] == 2600
    assert configured.bad_values >= 1


def test_a_late_reply_is_not_taken_for_the_next_cycles(configured: BarrettDriver, fake_bus, clock) -> None:
    """A reply that came after its cycle gave up is dropped: taken for the next cycle's,
    it would leave that cycle's own reply queued, and every later reading a cycle late."""
    fake_bus.set_joint_positions(np.full(7, 0.1))
    run(configured, clock, 1)
    late = pr.encode_position(12345)  # J1's reply to the last cycle, arriving only now
    fake_bus._push(1, pr.Group.MOTOR_POSITION, late)
    strays = configured._pucks.stray_frames  # type: ignore[union-attr]
    fake_bus.set_joint_positions(np.full(7, 0.2))
    run(configured, clock, 1)
    np.testing.assert_allclose(configured.read().arm.q, 0.2, atol=3e-4)
    assert configured._pucks.stray_frames == strays + 1  # type: ignore[union-attr]
    assert fake_bus._rx == deque()  # nothing left over for the next cycle


def test_replies_already_received_count_though_the_host_was_slow(fake_bus) -> None:
    """A reply that is in by the deadline is read even if the reading thread only gets
    there later (a loaded host): it was on time."""
    late_clock = iter([0.0] + [1.0] * 100)  # the deadline (0.0015) has passed at once
    pucks = PuckBus(PythonCanBus(fake_bus, fake_bus.name), clock=lambda: next(late_clock))
    pucks.send_get(pr.Group.WAM, M.P)
    got = pucks.collect([position_key(n) for n in pr.ARM_NODES], 0.0015)
    assert got.missing == set() and len(got.values) == 7


def test_joint_velocity_from_positions(configured: BarrettDriver, fake_bus, clock) -> None:
    q = np.zeros(7)
    for _ in range(100):
        q = q + 0.002 * np.array([0.5, 0, 0, -1.0, 0, 0, 0])
        fake_bus.set_joint_positions(q)
        run(configured, clock, 1)
    dq = configured.arm.read_state().dq
    assert dq[0] == pytest.approx(0.5, abs=0.02) and dq[3] == pytest.approx(-1.0, abs=0.02)


def test_hand_status_moving_reached_stalled(active: BarrettDriver, fake_bus, clock) -> None:
    poll = active.config.hand_every
    active.hand.command(hand_cmd(HandMode.POSITION, 1.0, 1.0, 1.0, 0.0))
    for _ in range(10 * poll):  # the fingers close while the commands go out, and after
        for n in (11, 12, 13):
            fake_bus.props[n][M.P] += 50
        run(active, clock, 1)
    assert active.hand.pending_writes == 0
    assert active.hand.read_state().status[:3] == (FingerStatus.MOVING,) * 3
    # F1 arrives and holds (puck in PID); F2 is blocked halfway for 6+ polls
    fake_bus.props[11][M.P] = round(cv.hand_angle_to_counts(1.0, 0))
    fake_bus.props[11][M.MODE] = pr.MotorMode.PID
    fake_bus.props[12][M.P] = round(cv.hand_angle_to_counts(0.5, 1))
    run(active, clock, 8 * poll)
    status = active.hand.read_state().status
    assert status[0] is FingerStatus.REACHED
    assert status[1] is FingerStatus.STALLED


def test_hand_initialize_homes_fingers_then_spread(active: BarrettDriver, fake_bus, clock) -> None:
    flush_hand(active, clock)
    active.hand.initialize()  # type: ignore[attr-defined]
    flush_hand(active, clock)
    assert [fake_bus.sets_to(n, M.CMD) for n in pr.HAND_NODES] == [[13], [13], [13], []]
    assert active.hand.read_state().status[0] is FingerStatus.MOVING
    for n in pr.HAND_NODES:
        fake_bus.props[n][M.MODE] = pr.MotorMode.IDLE  # fingers done
    run(active, clock, 5 * active.config.hand_every)
    assert fake_bus.sets_to(14, M.CMD) == [13]


def test_shutdown_releases_the_bus(active: BarrettDriver, fake_bus) -> None:
    active.shutdown()
    assert fake_bus.closed and active.lifecycle is Lifecycle.FINALIZED
    with pytest.raises(NotActiveError):
        active.read()


def test_a_new_torque_limit_alone_does_not_restart_the_move(active: BarrettDriver, fake_bus, clock) -> None:
    """The strain governor sends the same goals with lower torque limits: only MT goes
    out (E and MODE again would restart the move), and a blocked finger is still
    judged STALLED across the new limit."""
    poll = active.config.hand_every
    cmd = hand_cmd(HandMode.POSITION, 1.0, 1.0, 1.0, 0.0)
    active.hand.command(cmd)
    for _ in range(10 * poll):
        for n in (11, 12, 13):
            fake_bus.props[n][M.P] += 50
        run(active, clock, 1)
    assert active.hand.read_state().status[1] is FingerStatus.MOVING
    n_e, n_mode = len(fake_bus.sets_to(12, M.E)), len(fake_bus.sets_to(12, M.MODE))
    fake_bus.props[12][M.P] = round(cv.hand_angle_to_counts(0.5, 1))  # F2 blocked halfway
    lower = HandCommand(mode=cmd.mode, value=cmd.value, max_torque=np.array([0.9, 0.9, 0.9, 1.0]))
    active.hand.command(lower)
    flush_hand(active, clock)
    ipnm = fake_bus.props[12][M.IPNM]
    assert fake_bus.sets_to(12, M.MT)[-1] == int(math.floor(cv.hand_torque_to_puck(0.9, 1, ipnm)))
    assert len(fake_bus.sets_to(12, M.E)) == n_e and len(fake_bus.sets_to(12, M.MODE)) == n_mode
    run(active, clock, 8 * poll)
    assert active.hand.read_state().status[1] is FingerStatus.STALLED
    # a new goal is a new move: E and MODE again
    active.hand.command(hand_cmd(HandMode.POSITION, 1.2, 1.2, 1.2, 0.0))
    flush_hand(active, clock)
    assert len(fake_bus.sets_to(12, M.E)) == n_e + 1
