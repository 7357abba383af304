"""The WAM emulator frame by frame (its `handle`, no thread, no driver)."""

from __future__ import annotations

import uuid
from collections.abc import Iterator

import can
import numpy as np
import pytest

from grasp_hal.drivers.barrett import protocol as pr
from grasp_hal.sim_driver.wam_emulator import WamEmulator, units
from grasp_hal.sim_driver.wam_emulator.pucks import SafetyMode

M = pr.MotorProp


@pytest.fixture
def emu() -> Iterator[WamEmulator]:
    e = WamEmulator(f"test-{uuid.uuid4().hex}", asleep=(6,))
    yield e
    e.stop()


def frame(to: int, data: bytes) -> can.Message:
    return can.Message(arbitration_id=pr.node_bus_id(to), data=data, is_extended_id=False)


def get(emu: WamEmulator, to: int, prop: int) -> list[can.Message]:
    return emu.handle(frame(to, pr.encode_get(prop)))


def value_of(replies: list[can.Message]) -> int:
    assert len(replies) == 1
    return pr.decode_property_reply(bytes(replies[0].data))[1]


def test_a_sleeping_puck_answers_stat_only_until_woken(emu: WamEmulator) -> None:
    assert get(emu, 6, M.VERS) == [] and emu.stats.refused == 1
    assert value_of(get(emu, 6, M.STAT)) == pr.PuckStatus.RESET
    emu.handle(frame(6, pr.encode_set(M.STAT, pr.PuckStatus.READY)))
    assert value_of(get(emu, 6, M.VERS)) == 200
    reply = get(emu, 6, M.STAT)[0]
    assert pr.decode_bus_id(reply.arbitration_id) == (6, pr.Group.OTHER)


def test_a_group_get_of_positions_is_one_tick_and_seven_replies(emu: WamEmulator) -> None:
    replies = get(emu, pr.Group.WAM, M.P)
    assert emu.stats.ticks == 1
    awake = [n for n in pr.ARM_NODES if n != 6]  # J6 sleeps in its monitor: no position
    assert [pr.decode_bus_id(r.arbitration_id) for r in replies] == [
        (n, pr.Group.MOTOR_POSITION) for n in awake
    ]
    counts = [pr.decode_position(bytes(r.data))[0] for r in replies]
    assert counts == [units.arm_counts(emu.sim.sensed.q)[n - 1] for n in awake]


def test_torques_act_only_while_active_in_puck_units_clamped_to_mt(emu: WamEmulator) -> None:
    lower = pr.pack_torques(M.T, [-270, 0, 0, 0])  # J1: -0.1 N m at the motor (IPNM 2700)
    emu.handle(frame(pr.Group.LOWER_WAM, lower))
    emu.handle(frame(pr.Group.UPPER_WAM, pr.pack_torques(M.T, [0, 0, 0])))
    q0 = emu.sim.sensed.q.copy()
    for _ in range(20):
        get(emu, pr.Group.WAM, M.P)
    assert np.max(np.abs(emu.sim.sensed.q - q0)) < 1e-4  # IDLE: the brakes hold
    assert value_of(get(emu, 1, M.MODE)) == pr.MotorMode.IDLE
    emu.shift_activate()
    assert value_of(get(emu, 1, M.MODE)) == pr.MotorMode.TORQUE
    get(emu, pr.Group.WAM, M.P)
    assert emu.sim.arm.tau_cmd[0] == pytest.approx(-42 * -0.1)  # j2mp^T: J1 is -42:1
    emu.handle(frame(1, pr.encode_set(M.MT, 100)))
    emu.handle(frame(pr.Group.LOWER_WAM, pr.pack_torques(M.T, [-1000, 0, 0, 0])))
    get(emu, pr.Group.WAM, M.P)
    assert emu.sim.arm.tau_cmd[0] == pytest.approx(42 * 100 / 2700)


def test_software_cannot_raise_the_safety_mode_but_may_lower_it(emu: WamEmulator) -> None:
    set_mode = lambda m: emu.handle(frame(pr.SAFETY_NODE, pr.encode_set(pr.SafetyProp.MODE, m)))  # noqa: E731
    set_mode(SafetyMode.ACTIVE)
    assert emu.safety.mode is SafetyMode.IDLE and emu.stats.refused == 1
    emu.shift_activate()
    set_mode(SafetyMode.IDLE)
    assert emu.safety.mode is SafetyMode.IDLE
    set_mode(SafetyMode.ESTOP)
    set_mode(SafetyMode.IDLE)
    assert emu.safety.mode is SafetyMode.ESTOP and emu.stats.refused == 2
    emu.shift_idle()  # the button was not pressed: a software E-stop needs Shift+Idle only
    assert value_of(get(emu, pr.SAFETY_NODE, pr.SafetyProp.MODE)) == SafetyMode.IDLE
    assert get(emu, pr.Group.WHOLE_BUS, pr.SafetyProp.VERS)  # the whole-bus group ...
    assert all(pr.decode_bus_id(r.arbitration_id)[0] != pr.SAFETY_NODE
               for r in get(emu, pr.Group.WHOLE_BUS, pr.SafetyProp.VERS))  # ... is not the module


def test_a_hand_move_reports_trapezoidal_then_its_hold_mode(emu: WamEmulator) -> None:
    goal = round(1.0 * 4096 / (2 * np.pi) * 125)  # F1's inner link to 1 rad
    for prop, v in ((M.MV, 50), (M.E, goal), (M.MODE, pr.MotorMode.TRAPEZOIDAL)):
        emu.handle(frame(11, pr.encode_set(prop, v)))
    assert value_of(get(emu, 11, M.MODE)) == pr.MotorMode.TRAPEZOIDAL
    for _ in range(400):
        get(emu, pr.Group.WAM, M.P)
    assert value_of(get(emu, 11, M.MODE)) == pr.MotorMode.IDLE  # F1's HOLD is 0
    assert emu.sim.sensed.inner[0] == pytest.approx(1.0, abs=0.03)
    primary, secondary = pr.decode_position(bytes(get(emu, 11, M.P)[0].data))
    assert secondary is not None and abs(primary - goal) < 0.03 * 4096 / (2 * np.pi) * 125


def test_ft_replies_are_raw_counts_after_the_tare(emu: WamEmulator) -> None:
    replies = get(emu, pr.FT_NODE, pr.FtProp.FT)
    assert [pr.decode_bus_id(r.arbitration_id)[1] for r in replies] == [pr.Group.FT_FORCE, pr.Group.FT_TORQUE]
    force, status = pr.decode_triplet(bytes(replies[0].data))
    assert status is None and list(force) == units.ft_raw(emu.sim.sensed.ft[:3], emu.sim.sensed.ft[3:])[0]
    emu.handle(frame(pr.FT_NODE, pr.encode_set(pr.FtProp.FT, 0)))
    force, _ = pr.decode_triplet(bytes(get(emu, pr.FT_NODE, pr.FtProp.FT)[0].data))
    assert max(abs(v) for v in force) < 0.5 * 256  # within the sim's noise of zero
    emu.handle(frame(pr.FT_NODE, pr.encode_set(pr.FtProp.FT, 5)))
    assert emu.ft.tares == 1 and emu.stats.refused == 1


def test_its_own_errors_are_counted_not_raised(emu: WamEmulator, monkeypatch: pytest.MonkeyPatch) -> None:
    def broken() -> None:
        raise RuntimeError("physics exploded")

    monkeypatch.setattr(emu, "_tick", broken)
    assert get(emu, pr.Group.WAM, M.P) == []
    assert emu.stats.errors == 1 and emu.stats.reasons["RuntimeError: physics exploded"] == 1
    assert emu.handle(frame(0x408, b"\x30")) == [] and emu.stats.unknown == 1  # no group 8
    reply = can.Message(arbitration_id=pr.encode_bus_id(3, pr.Group.OTHER), data=bytes(6), is_extended_id=False)
    assert emu.handle(reply) == [] and emu.stats.ignored == 1  # another node's reply
