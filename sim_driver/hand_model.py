"""The BH8-280's motors, clutch and puck logic, on top of MuJoCo's finger joints.

Each finger motor turns the inner link through a 125:1 gear and, by the
TorqueSwitch linkage, the distal link at 1/3 of the inner angle. When the
inner link meets a torque above the breakaway threshold (it is blocked), the
clutch slips: the inner link stays where it is and the motor drives the distal
link alone (93.75:1). A position move that makes no progress for 6 cycles
while far from its goal is STALLED (OWD's rule), and the puck stops pushing.

Positions are in "motor units": the inner-link angle the motor would give
without breakaway [rad].
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from grasp_hal.hal.hand import BH280_RANGES, FingerStatus, HandCommand, HandMode, HandRanges

INNER_RATIO = 125.0
DISTAL_RATIO = 93.75
#: Distal turn per motor turn after breakaway, relative to the inner gear.
BREAKAWAY_GAIN = INNER_RATIO / DISTAL_RATIO
#: Inner-joint torque at which the TorqueSwitch slips [N m].
BREAKAWAY_TORQUE = 1.2
#: How far the setpoint may run ahead of the measured motor position [rad].
MAX_LAG = 0.12
#: OWD calls a finger stalled when its encoder stays put for 6 of its hand
#: cycles; at the 500 Hz control rate that window is about 100 ms.
STALL_CYCLES = 50
STALL_EPS = 0.004  # [rad] of progress a moving finger must make per window
REACHED_TOL = 0.02  # [rad]


def clip(x: float, lo: float, hi: float) -> float:
    """``float(np.clip(x, lo, hi))`` for one float: numpy's comparisons in its
    order (a NaN passes through), without a ufunc call."""
    x = float(x)
    if x != x:
        return x
    y = x if x > lo else float(lo)
    if y != y:
        return y
    return y if y < hi else float(hi)


def _floats(v: Any) -> list[float]:
    return v.tolist() if isinstance(v, np.ndarray) else [float(x) for x in v]


@dataclass
class MotorState:
    mode: HandMode = HandMode.POSITION
    goal: float = 0.0
    setpoint: float = 0.0
    vmax: float = 2.5
    tmax: float = 1.8
    value: float = 0.0
    status: FingerStatus = FingerStatus.IDLE
    stall_count: int = 0
    last_pos: float = 0.0


class HandModel:
    """Computes the finger servo targets each control tick and the finger status."""

    def __init__(self, ranges: HandRanges = BH280_RANGES) -> None:
        self.ranges = ranges
        self.motors = [MotorState() for _ in range(4)]
        self.breakaway = [False, False, False]
        self.break_at = [0.0, 0.0, 0.0]

    def reset(self, inner: np.ndarray, spread: float) -> None:
        self.breakaway = [False, False, False]
        for i in range(len(self.motors)):
            pos = float(inner[i]) if i < 3 else float(spread)
            self.motors[i] = MotorState(goal=pos, setpoint=pos, last_pos=pos, status=FingerStatus.REACHED)

    def motor_position(self, i: int, inner: float, distal: float) -> float:
        """The motor encoder, in motor units, from the joint angles."""
        if i < 3 and self.breakaway[i]:
            b = self.break_at[i]
            return b + (distal - b * self.ranges.coupling) / BREAKAWAY_GAIN
        return inner

    def command(self, cmd: HandCommand) -> None:
        r = self.ranges
        values = cmd.value.tolist()
        max_velocity = cmd.max_velocity.tolist()
        max_torque = cmd.max_torque.tolist()
        for i, m in enumerate(self.motors):
            lo, hi = (r.inner[0], r.inner_command_max) if i < 3 else r.spread
            vcap = r.finger_speed if i < 3 else r.spread_speed
            tcap = r.finger_torque if i < 3 else r.spread_torque
            mode = cmd.mode[i]
            value = values[i]
            m.vmax = min(max_velocity[i], vcap)
            m.tmax = min(max_torque[i], tcap)
            if mode == HandMode.POSITION:
                goal = clip(value, lo, hi)
                if m.mode != HandMode.POSITION or abs(goal - m.goal) > 1e-9:
                    m.status = FingerStatus.MOVING
                    m.stall_count = 0
                m.goal = goal
            elif mode == HandMode.VELOCITY:
                m.value = clip(value, -vcap, vcap)
                m.status = FingerStatus.MOVING if abs(m.value) > 0 else FingerStatus.REACHED
            elif mode == HandMode.TORQUE:
                m.value = clip(value, -tcap, tcap)
                m.status = FingerStatus.MOVING
            m.mode = mode

    def tick(self, dt: float, inner: np.ndarray, distal: np.ndarray, spread: float,
             inner_force: np.ndarray, kp_inner: float) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
        """Advance one control period.

        Returns the servo targets (inner[3], distal[3], spread) and the inner
        force limits [N m] to apply until the next tick.
        """
        it, dt_, st, tlim = self.tick_floats(dt, _floats(inner), _floats(distal), float(spread),
                                             _floats(inner_force), kp_inner)
        return np.array(it), np.array(dt_), st, np.array(tlim)

    def tick_floats(self, dt: float, inner_l: list[float], distal_l: list[float], spread: float,
                    force_l: list[float], kp_inner: float) -> tuple[list[float], list[float], float, list[float]]:
        """`tick` on plain floats (the same IEEE arithmetic as numpy scalars, at a
        fraction of the cost): lists of 3 floats in, lists out."""
        r = self.ranges
        inner_t = [0.0, 0.0, 0.0]
        distal_t = [0.0, 0.0, 0.0]
        tlim = [0.0, 0.0, 0.0, 0.0]
        f_lo, f_hi = r.inner[0], r.inner_command_max
        s_lo, s_hi = r.spread
        breakaway = self.breakaway
        POSITION, VELOCITY, TORQUE = HandMode.POSITION, HandMode.VELOCITY, HandMode.TORQUE
        for i, m in enumerate(self.motors):
            if i < 3:
                if breakaway[i]:
                    pos = self.motor_position(i, inner_l[i], distal_l[i])
                else:
                    pos = inner_l[i]
                lo, hi = f_lo, f_hi
            else:
                pos, lo, hi = spread, s_lo, s_hi
            mode = m.mode
            if mode == POSITION:
                err = m.goal - m.setpoint
                step = clip(err, -m.vmax * dt, m.vmax * dt)
                # a blocked motor does not wind its setpoint up
                if abs(m.setpoint + step - pos) <= MAX_LAG or abs(m.setpoint + step - pos) < abs(m.setpoint - pos):
                    m.setpoint += step
                self._update_status(m, pos)
            elif mode == VELOCITY:
                nxt = clip(m.setpoint + m.value * dt, lo, hi)
                if abs(nxt - pos) <= MAX_LAG:
                    m.setpoint = nxt
            elif mode == TORQUE:
                # push with the asked torque: a position servo aimed past the finger
                m.setpoint = pos + m.value / kp_inner
            else:  # IDLE: motor off, the finger stays where it is
                m.setpoint = pos
            tlim[i] = m.tmax
            if i < 3:
                inner_t[i], distal_t[i] = self._finger_targets(i, m, inner_l[i], distal_l[i], force_l[i])
        return inner_t, distal_t, self.motors[3].setpoint, tlim

    def _update_status(self, m: MotorState, pos: float) -> None:
        if m.status == FingerStatus.STALLED:
            return
        if abs(m.goal - pos) < REACHED_TOL and abs(m.goal - m.setpoint) < 1e-9:
            m.status = FingerStatus.REACHED
            m.stall_count = 0
        elif abs(m.goal - pos) >= REACHED_TOL:
            m.status = FingerStatus.MOVING
            if m.stall_count == 0:
                m.last_pos = pos  # start of a window
            m.stall_count += 1
            if abs(pos - m.last_pos) >= STALL_EPS:
                m.stall_count = 0
            elif m.stall_count >= STALL_CYCLES:
                m.status = FingerStatus.STALLED
                m.setpoint = pos  # the puck stops the move and holds
                m.goal = pos

    def _finger_targets(self, i: int, m: MotorState, inner: float, distal: float,
                        inner_force: float) -> tuple[float, float]:
        r = self.ranges
        c = r.coupling
        closing = m.setpoint > inner + 0.01
        if not self.breakaway[i] and closing and inner_force >= BREAKAWAY_TORQUE:
            self.breakaway[i] = True
            self.break_at[i] = inner
        if self.breakaway[i] and m.setpoint <= self.break_at[i]:
            self.breakaway[i] = False  # reopened past the breakaway point: clutch re-engaged
        if self.breakaway[i]:
            b = self.break_at[i]
            d = b * c + (m.setpoint - b) * BREAKAWAY_GAIN
            return b, clip(d, r.outer[0], r.outer[1])
        return m.setpoint, clip(m.setpoint * c, r.outer[0], r.outer[1])

    def status(self) -> tuple[FingerStatus, ...]:
        return tuple(m.status for m in self.motors)
