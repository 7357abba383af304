"""The unchanged BarrettDriver over python-can's virtual bus against the emulated WAM.

Each test starts the driver with ``can_bus="emulator"`` (a `WamEmulator` thread
on a fresh virtual channel, MuJoCo behind it, in lockstep with the driver's
sends) and runs real bus cycles; the driver's clock counts cycles.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable, Iterator
from typing import Any

import can
import mujoco
import numpy as np
import pytest

from grasp_hal.drivers.barrett import conversions as cv
from grasp_hal.drivers.barrett import protocol as pr
from grasp_hal.drivers.barrett.driver import BarrettDriver
from grasp_hal.drivers.barrett.errors import BusTimeoutError, SafetyInterlockError
from grasp_hal.drivers.barrett.safety import SafetyMode
from grasp_hal.hal.arm import WAM7_HOME, WAM7_KD, WAM7_KP, ArmCommand
from grasp_hal.hal.driver import Lifecycle
from grasp_hal.hal.errors import ConfigurationError
from grasp_hal.hal.hand import FingerStatus, HandCommand, HandMode
from grasp_hal.robot_model.description import dh_forward
from grasp_hal.sim_driver.driver import READY_Q, SimDriver
from grasp_hal.sim_driver.wam_emulator import WamEmulator
from grasp_hal.sim_driver.wam_emulator.pucks import PendantRefused

#: A box between the fingers of the hand at READY (palm at world (0.55, 0, 0.25), facing down).
BOX = [{"type": "box", "size": [0.03, 0.03, 0.03], "pos": [0.55, 0.0, 0.19]}]
#: Palm surface beyond the wrist flange [m] (robot-facts: 0.06 + 0.08).
TOOL = np.array([0.0, 0.0, 0.14, 1.0])

MakeDriver = Callable[..., BarrettDriver]


class CycleClock:
    """The driver's clock, one control period a cycle: the silence watchdog then counts
    cycles, not the wall time a loaded machine (or a pause of the test) lets pass."""

    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def emulator_of(driver: BarrettDriver) -> WamEmulator:
    assert driver.bus is not None
    return driver.bus.raw.emulator  # type: ignore[attr-defined, no-any-return]


@pytest.fixture
def make_driver() -> Iterator[MakeDriver]:
    made: list[BarrettDriver] = []

    def make(emulator: dict[str, Any] | None = None, **config: Any) -> BarrettDriver:
        d = BarrettDriver(can_bus="emulator", can_bus_options=emulator or {}, clock=CycleClock(), **config)
        made.append(d)
        d.configure()
        return d

    yield make
    for d in made:
        d.shutdown()


def cycle(driver: BarrettDriver) -> None:
    driver._clock.t += driver.control_period  # type: ignore[attr-defined]
    driver.cycle()


def run(driver: BarrettDriver, cycles: int) -> None:
    for _ in range(cycles):
        cycle(driver)


def wait_until(condition: Callable[[], bool], timeout: float = 2.0) -> bool:
    """Whether `condition` holds within `timeout` [s] (the emulator answers from its thread)."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.001)
    return True


def tool_position(q: np.ndarray) -> np.ndarray:
    return (dh_forward(q)[-1] @ TOOL)[:3]


class Gravity:
    """g(q) [N m] of the simulated arm and hand, from a model of their own."""

    def __init__(self) -> None:
        sim = SimDriver()
        sim.configure()
        self.model, self.data = sim.model, mujoco.MjData(sim.model)
        self.qadr, self.vadr = sim._arm_qadr, sim._arm_vadr
        self.data.qpos[:] = sim.data.qpos

    def __call__(self, q: np.ndarray) -> np.ndarray:
        self.data.qpos[self.qadr] = q
        mujoco.mj_forward(self.model, self.data)
        return self.data.qfrc_bias[self.vadr].copy()


# --------------------------------------------------------------- configure


def test_configure_reads_the_simulated_robot_in_bus_units(make_driver: MakeDriver) -> None:
    d = make_driver()
    emu = emulator_of(d)
    assert d.lifecycle is Lifecycle.INACTIVE and d.safety_mode is SafetyMode.IDLE
    # one encoder count is 2 pi / 4096 / 42 rad at J1 and 2 pi / 4096 / 9.7 at J5/J6
    np.testing.assert_allclose(d.read().arm.q, emu.sim.sensed.q, atol=3e-4)
    assert d.puck_info[3]["IPNM"] == emu.pucks[3].ipnm != emu.pucks[2].ipnm
    assert emu.ft.tares == 1  # tared on configure, as libbarrett does
    assert np.all(np.abs(d.read().ft.force) < 0.5)
    np.testing.assert_allclose(d.read().hand.inner, emu.sim.sensed.inner, atol=1e-3)
    assert emu.stats.malformed == emu.stats.unknown == emu.stats.refused == emu.stats.errors == 0


def test_sleeping_pucks_are_woken_and_an_unzeroed_wam_is_zeroed_at_home(
    make_driver: MakeDriver,
) -> None:
    d = make_driver({"asleep": [5, 12], "zeroed": False}, zero_at_home=True, wake_up_time=0.0)
    emu = emulator_of(d)
    assert all(emu.pucks[n].awake for n in (5, 12)) and emu.safety.zeroed
    # the encoders now read home although the sim's arm is where it was (READY)
    np.testing.assert_allclose(d.read().arm.q, WAM7_HOME, atol=3e-4)
    assert np.max(np.abs(emu.sim.sensed.q - READY_Q)) < 1e-3


def test_a_bad_emulator_option_is_a_configuration_error() -> None:
    with pytest.raises(ConfigurationError, match="bus 'emulator': bad can_bus_options.*colour"):
        BarrettDriver(can_bus="emulator", can_bus_options={"colour": "blue"}).configure()
    with pytest.raises(ConfigurationError, match=r"safety_mode='ON'.*\['ESTOP', 'IDLE', 'ACTIVE'\]"):
        BarrettDriver(can_bus="emulator", can_bus_options={"safety_mode": "ON"}).configure()
    with pytest.raises(ConfigurationError, match="lockstep='yes' is invalid; allowed: true or false"):
        BarrettDriver(can_bus="emulator", can_bus_options={"lockstep": "yes"}).configure()


# -------------------------------------------------------------------- arm


def test_a_small_joint_move_matches_the_sim_driver_within_a_millimetre(
    make_driver: MakeDriver,
) -> None:
    """The same PD + gravity controller, tracking a minimum-jerk move of every joint,
    on the sim driver and through the bus (encoder counts, puck torques, the
    driver's velocity filter in between)."""
    gravity = Gravity()
    step = np.array([0.15, -0.1, 0.1, 0.15, -0.2, 0.2, 0.3])
    duration = 0.5  # [s]

    def control(q: np.ndarray, dq: np.ndarray, t: float) -> ArmCommand:
        s = min(t / duration, 1.0)
        target = READY_Q + step * (10 * s**3 - 15 * s**4 + 6 * s**5)
        return ArmCommand(tau=gravity(q) + WAM7_KP * (target - q) - WAM7_KD * dq)

    ref = SimDriver()
    ref.configure()
    ref.activate()
    d = make_driver()
    d.activate()  # in IDLE: the torques stream ...
    emulator_of(d).shift_activate()  # ... and act once a person presses Shift+Activate
    gaps = []
    for k in range(400):  # 0.8 s
        t = k * d.control_period
        s = ref.arm.read_state()
        ref.arm.command_torque(control(s.q, s.dq, t))
        ref.cycle()
        b = d.arm.read_state()
        d.arm.command_torque(control(b.q, b.dq, t))
        cycle(d)
        gaps.append(np.linalg.norm(tool_position(ref.arm.read_state().q) - tool_position(d.arm.read_state().q)))
    moved = np.linalg.norm(tool_position(ref.arm.read_state().q) - tool_position(READY_Q))
    left = np.linalg.norm(tool_position(ref.arm.read_state().q) - tool_position(READY_Q + step))
    assert moved > 0.1 and left < 0.005  # a real move: over 10 cm at the tool, to its goal
    assert max(gaps) < 1e-3, f"tool positions differ by up to {max(gaps) * 1000:.2f} mm"
    assert d.lifecycle is Lifecycle.ACTIVE and not d.fault


def test_zero_torque_lets_the_arm_fall_only_once_active(make_driver: MakeDriver) -> None:
    d = make_driver()
    emu = emulator_of(d)
    d.activate()  # zero torques stream; the WAM is IDLE, so the sim's brakes hold it
    run(d, 100)
    q0 = d.read().arm.q
    assert np.max(np.abs(q0 - READY_Q)) < 1e-3
    emu.shift_activate()
    run(d, 100)
    assert abs(d.read().arm.q[1] - q0[1]) > 0.05  # the shoulder falls without gravity support


# ------------------------------------------------------------------- hand


def test_hand_closes_on_a_box_with_strain_and_opens_again(make_driver: MakeDriver) -> None:
    # the WAM stays IDLE, so the sim's brakes hold the arm; the hand pucks move regardless
    d = make_driver({"sim": {"obstacles": BOX}})
    emu = emulator_of(d)
    d.activate()
    unloaded = np.array(d.read().strain.raw)
    spread = math.radians(60)
    d.hand.command(HandCommand(mode=(HandMode.POSITION,) * 4, value=np.array([2.0, 2.0, 2.0, spread])))
    peak = np.zeros(3)
    for _ in range(450):
        cycle(d)
        peak = np.maximum(peak, np.abs(np.array(d.read().strain.raw) - unloaded))
    state = d.read()
    # stalled on the box, the gauges are steady: what the driver read is what the sim gave
    assert np.max(np.abs(np.array(state.strain.raw) - emu.sim.sensed.strain)) < 30
    assert np.all(state.hand.inner > 1.2) and np.all(state.hand.inner < 1.6)  # on the box
    assert state.hand.status[:3] == (FingerStatus.STALLED,) * 3
    assert np.all(peak > 50), peak  # the paper's contact threshold, on every finger
    d.hand.command(HandCommand(mode=(HandMode.POSITION,) * 4, value=np.array([0.2, 0.2, 0.2, spread])))
    run(d, 450)
    state = d.read()
    np.testing.assert_allclose(state.hand.inner, 0.2, atol=0.03)
    assert state.hand.status[:3] == (FingerStatus.REACHED,) * 3
    assert np.all(np.abs(np.array(state.strain.raw) - unloaded) < 25)


# -------------------------------------------------------------------- F/T


def mean_force(driver: BarrettDriver, cycles: int) -> np.ndarray:
    """The F/T force [N] averaged over `cycles` (the welded payload swings about +-1 N)."""
    out = []
    for _ in range(cycles):
        cycle(driver)
        out.append(driver.read().ft.force)
    return np.mean(out, axis=0)


def test_ft_reads_a_payload_and_tares_it_away(make_driver: MakeDriver) -> None:
    d = make_driver({"sim": {"object": "hammer"}})  # IDLE: the sim's brakes hold the arm
    emu = emulator_of(d)
    before = mean_force(d, 20)
    assert np.linalg.norm(before) < 0.5  # tared at configure
    with emu._lock:
        emu.sim.attach_object_to_hand()
    run(d, 50)
    weight = emu.sim.object_spec.total_mass * 9.81  # type: ignore[union-attr]
    loaded = mean_force(d, 150)
    assert np.linalg.norm(loaded - before) == pytest.approx(weight, rel=0.1)
    # the driver's newtons are the wire's raw counts, 1/256 N each
    raw = d.read().ft.force * 256
    np.testing.assert_array_equal(raw, np.round(raw))
    d.ft.tare()
    assert d.read().ft.force.tolist() == [0.0, 0.0, 0.0]
    assert wait_until(lambda: emu.ft.tares == 2)
    # the tare averages 50 ms of a payload that swings (about +-1 N in the sim): the
    # weight is gone to within that swing
    assert np.linalg.norm(mean_force(d, 150)) < 0.2 * weight


# ----------------------------------------------------------------- safety


def test_an_estop_latches_and_the_bus_cannot_release_it(make_driver: MakeDriver) -> None:
    d = make_driver({"safety_mode": "ACTIVE"})
    emu = emulator_of(d)
    d.activate()
    run(d, 10)
    emu.press_estop()
    run(d, d.config.hand_every * d.config.safety_every + 1)  # one safety poll at least
    assert d.lifecycle is Lifecycle.INACTIVE and "ESTOP" in d.fault
    with pytest.raises(SafetyInterlockError, match="ESTOP -> IDLE"):
        d.set_safety_mode(SafetyMode.IDLE)
    # software that asks anyway, past the driver: the module ignores it
    with can.Bus(interface="virtual", channel=emu.channel) as rogue:
        for mode in (SafetyMode.IDLE, SafetyMode.ACTIVE):
            rogue.send(can.Message(arbitration_id=pr.node_bus_id(pr.SAFETY_NODE),
                                   data=pr.encode_set(pr.SafetyProp.MODE, mode), is_extended_id=False))
        assert wait_until(lambda: emu.safety.refused_modes == 2)
    assert emu.safety.mode.name == "ESTOP"
    with pytest.raises(SafetyInterlockError, match="ESTOP"):
        d.activate()
    with pytest.raises(PendantRefused, match="still pressed"):
        emu.shift_idle()
    emu.release_estop()
    with pytest.raises(PendantRefused, match="Shift\\+Idle first"):
        emu.shift_activate()
    emu.shift_idle()  # the person's move
    d.activate()
    emu.shift_activate()
    run(d, d.config.hand_every * d.config.safety_every + 1)
    assert d.safety_mode is SafetyMode.ACTIVE and d.lifecycle is Lifecycle.ACTIVE
    d.set_safety_mode(SafetyMode.ESTOP)  # software may always E-stop
    assert wait_until(lambda: emu.safety.mode.name == "ESTOP") and d.fault == "software E-stop"


# ------------------------------------------------------------- bad frames


def test_bad_frames_are_counted_and_the_driver_runs_on(make_driver: MakeDriver) -> None:
    d = make_driver({"safety_mode": "ACTIVE"})
    emu = emulator_of(d)
    d.activate()
    bad = [
        can.Message(arbitration_id=0x3, is_error_frame=True),
        can.Message(arbitration_id=0x3, data=b"\x30", is_extended_id=True),
        can.Message(arbitration_id=0x3, data=b"", is_extended_id=False),  # empty
        can.Message(arbitration_id=0x3, data=b"\x30\x00", is_extended_id=False),  # 2-byte GET
        can.Message(arbitration_id=0x3, data=b"\xb0\x00\x01", is_extended_id=False),  # 3-byte SET
        can.Message(arbitration_id=20, data=b"\x30", is_extended_id=False),  # no node 20
        can.Message(arbitration_id=0x3, data=bytes([99]), is_extended_id=False),  # no property 99
        can.Message(arbitration_id=0x3, data=pr.encode_set(pr.MotorProp.VERS, 1), is_extended_id=False),
        can.Message(arbitration_id=0x3, data=pr.encode_set(pr.MotorProp.MODE, 9), is_extended_id=False),
        can.Message(arbitration_id=0x401, data=pr.pack_torques(pr.MotorProp.V, [1, 2, 3, 4]),
                    is_extended_id=False),
    ]
    with can.Bus(interface="virtual", channel=emu.channel) as rogue:
        for msg in bad:
            rogue.send(msg)
        run(d, 20)
        assert wait_until(lambda: emu.stats.received >= len(bad) + 20 * 4)
    s = emu.stats
    assert (s.unknown, s.malformed, s.refused, s.errors) == (3, 3, 4, 0), s.reasons
    assert emu.pucks[3].props[pr.MotorProp.VERS] == 200  # refused writes changed nothing
    run(d, 20)
    assert d.lifecycle is Lifecycle.ACTIVE and not d.fault


@pytest.mark.parametrize(
    ("node", "name"), [(5, "arm puck J5 (CAN node 5)"), (13, "hand puck F3 (CAN node 13)")]
)
def test_a_silent_puck_faults_the_driver_within_its_watchdog(
    make_driver: MakeDriver, node: int, name: str
) -> None:
    d = make_driver({"safety_mode": "ACTIVE"})
    emu = emulator_of(d)
    d.activate()
    run(d, 30)
    emu.silent.add(node)
    start = d.time()
    with pytest.raises(BusTimeoutError, match=rf"barrett driver: {re.escape(name)} silent"):
        run(d, 1000)
    elapsed = d.time() - start
    # allowed: max_silence beyond the puck's own poll period, plus the cycle that notices
    period = d.config.hand_every * d.control_period if node in pr.HAND_NODES else d.control_period
    assert d.config.max_silence < elapsed <= d.config.max_silence + period + 2 * d.control_period
    assert d.lifecycle is Lifecycle.INACTIVE and name in d.fault


def test_the_emulators_units_agree_with_the_drivers_conversions() -> None:
    from grasp_hal.sim_driver.wam_emulator import units

    np.testing.assert_array_equal(units.J2MP, cv.WAM7_J2MP)
    assert units.CTS == cv.COUNTS_PER_REV and units.IPNM == cv.DEFAULT_IPNM
    assert units.HAND_RATIOS == cv.HAND_RATIOS
    assert (units.FT_FORCE_SCALE, units.FT_TORQUE_SCALE) == (
        cv.FT_FORCE_COUNTS_PER_N, cv.FT_TORQUE_COUNTS_PER_NM)
    motor, breakaway = units.finger_counts(1.1, 0.6)  # after breakaway: not 1/3 coupled
    inner, distal = cv.finger_angles_from_counts(motor, breakaway)
    assert (inner, distal) == (pytest.approx(1.1, abs=1e-3), pytest.approx(0.6, abs=1e-3))
    q = READY_Q + 0.3
    np.testing.assert_allclose(cv.motor_counts_to_joint_positions(units.arm_counts(q)), q, atol=3e-4)
    tau = np.array([5.0, -3.0, 2.0, 1.0, 0.5, -0.5, 0.2])
    pt = cv.joint_torques_to_puck_torques(tau)
    np.testing.assert_allclose(units.arm_joint_torques(pt, np.full(7, 2700.0)), tau, atol=1e-9)
