"""Finger commands: a position command for the fingers and the spread, settled fingers, and a
command that keeps stalled fingers where they are."""

from __future__ import annotations

import numpy as np

from grasp_hal.hal.hand import FingerStatus, HandCommand, HandMode
from grasp_hal.hal.messages import StateMsg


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
