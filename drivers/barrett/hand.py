"""The BH8-280 as a `hal.hand.Hand`: pucks 11-14 (F1, F2, F3, SPREAD).

A command is clamped to the hand's ranges and turned into puck property
writes (libbarrett ``Hand``: E + MODE=TRAPEZOIDAL for position, V +
MODE=VELOCITY for velocity, MODE=TORQUE + T for torque, with MV/MT as the
speed and torque limits). The writes are queued and the driver sends a few per
cycle, so a hand command never delays the arm's torques. The motion status is
derived from the pucks' MODE and encoders the way OWD does: a finger that is
far from its goal and whose encoder has not changed for 6 polls is stalled.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from grasp_hal.drivers.barrett import conversions as cv
from grasp_hal.drivers.barrett import protocol as pr
from grasp_hal.hal.hand import (
    BH280_GEOMETRY,
    BH280_RANGES,
    N_FINGERS,
    N_MOTORS,
    FingerStatus,
    Hand,
    HandCommand,
    HandGeometry,
    HandMode,
    HandRanges,
    HandState,
)

#: Polls with an unchanged encoder after which a moving motor is stalled (OWD).
STALL_POLLS = 6
#: Encoder change [counts] below which a motor counts as not moving.
STILL_COUNTS = 10
#: Distance from the goal [rad] within which a finished move has reached it.
REACHED_TOLERANCE = 0.05
#: Polls after a command before the puck's reported MODE is trusted (the first
#: replies may predate the command).
SETTLE_POLLS = 3
#: Distal angle beyond the 1/3 coupling [rad] that means the TorqueSwitch broke away.
BREAKAWAY_THRESHOLD = 0.03
_DONE_MODES = (pr.MotorMode.IDLE, pr.MotorMode.PID)


class _Gate(Protocol):
    def require_active(self, device: str) -> None: ...


Write = tuple[int, int, int]  # (node, property, value)


@dataclass
class _Motor:
    """What the driver knows and wants of one hand motor."""

    mode: HandMode = HandMode.IDLE
    value: float = 0.0
    sent: tuple[HandMode, float, float, float] | None = None
    polls_since_command: int = 0
    seen_moving: bool = False
    unchanged_polls: int = 0
    last_counts: int | None = None
    puck_mode: int | None = None
    status: FingerStatus = FingerStatus.IDLE


class BarrettHand(Hand):
    """The four hand pucks.

    Args:
        gate: what says whether commands are allowed (the driver).
        cts: counts per revolution of pucks 11-14.
        ipnm: puck torque units per motor N m of pucks 11-14.
        nodes: CAN node ids of F1, F2, F3, SPREAD.
    """

    def __init__(
        self,
        gate: _Gate,
        cts: Sequence[int],
        ipnm: Sequence[int],
        nodes: Sequence[int] = pr.HAND_NODES,
        geometry: HandGeometry = BH280_GEOMETRY,
        ranges: HandRanges = BH280_RANGES,
    ) -> None:
        self.geometry = geometry
        self.ranges = ranges
        self._gate = gate
        self._cts = [float(c) for c in cts]
        self._ipnm = [float(i) for i in ipnm]
        self._nodes = tuple(nodes)
        self._motors = [_Motor() for _ in range(N_MOTORS)]
        self._pending: list[list[tuple[int, int]]] = [[] for _ in range(N_MOTORS)]
        self._limit_only = [False] * N_MOTORS  # the queue holds a new MT of a running move only
        self._hi_stage = 0  # 0: none, 1: fingers initializing, 2: spread initializing
        self._hi_polls = 0
        self._state = HandState(inner=np.zeros(N_FINGERS), outer=np.zeros(N_FINGERS), spread=0.0)
        self.clamped = 0

    # ---------------------------------------------------------- hal.Hand

    def read_state(self) -> HandState:
        return self._state

    def command(self, command: HandCommand) -> HandCommand:
        self._gate.require_active("hand")
        applied = self.clamp(command)
        self.clamped += not _same(applied, command)
        self._apply(applied, force=False)
        return applied

    def initialize(self) -> None:
        """Home the hand (CMD HI): fingers first, then the spread (libbarrett order).

        Needed once after the hand is powered, before position moves mean anything.
        Progress shows as MOVING in the state; done when all motors are IDLE.
        """
        self._gate.require_active("hand")
        for i in range(N_FINGERS):
            self._pending[i] = [(pr.MotorProp.CMD, pr.HAND_CMD_HI)]
            self._motors[i] = _Motor(last_counts=self._motors[i].last_counts)
        self._hi_stage, self._hi_polls = 1, 0

    # ------------------------------------------------------------ clamping

    def clamp(self, command: HandCommand, goal_max: float | None = None) -> HandCommand:
        """`command` within the hand's ranges (what `command` would apply).

        Args:
            command: the requested command.
            goal_max: largest finger position goal [rad]; OWD's 2.4 by default.
        """
        r = self.ranges
        top = r.inner_command_max if goal_max is None else goal_max
        values, speeds, torques = [], [], []
        for i, mode in enumerate(command.mode):
            finger = i < N_FINGERS
            v_max = r.finger_speed if finger else r.spread_speed
            t_max = r.finger_torque if finger else r.spread_torque
            speed = min(float(command.max_velocity[i]), v_max)
            torque = min(float(command.max_torque[i]), t_max)
            value = float(command.value[i])
            if mode is HandMode.POSITION:
                lo, hi = (r.inner[0], top) if finger else r.spread
                value = min(max(value, lo), hi)
            elif mode is HandMode.VELOCITY:
                value = min(max(value, -v_max), v_max)
            elif mode is HandMode.TORQUE:
                value = min(max(value, -torque), torque)
            else:
                value = 0.0
            values.append(value)
            speeds.append(speed)
            torques.append(torque)
        return HandCommand(
            mode=command.mode,
            value=np.array(values),
            max_velocity=np.array(speeds),
            max_torque=np.array(torques),
        )

    # ------------------------------------------------------ driver-facing

    def hold(self) -> HandCommand:
        """Command every motor to stay where it is (activation, deactivation)."""
        applied = self.clamp(HandCommand.hold(self._state), goal_max=self.ranges.inner[1])
        self._apply(applied, force=True)
        return applied

    @property
    def pending_writes(self) -> int:
        return sum(len(p) for p in self._pending)

    def pop_writes(self, limit: int | None = None) -> list[Write]:
        """Up to `limit` queued property writes, in order, motor by motor."""
        out: list[Write] = []
        for i, queue in enumerate(self._pending):
            while queue and (limit is None or len(out) < limit):
                prop, value = queue.pop(0)
                out.append((self._nodes[i], prop, value))
                if not queue and self._limit_only[i]:
                    self._limit_only[i] = False  # a new torque limit of a running move
                elif not queue:
                    # The command is on the bus only now: start judging its motion.
                    m = self._motors[i]
                    m.polls_since_command, m.seen_moving, m.unchanged_polls = 0, False, 0
                    self._hi_polls = 0
        return out

    def update_positions(self, primary: Sequence[int], secondary: Sequence[int | None]) -> None:
        """Take new encoder readings [counts] of the four motors (secondary may be None)."""
        inner, outer, breakaway = [], [], []
        for i in range(N_FINGERS):
            a, b = cv.finger_angles_from_counts(primary[i], secondary[i], self._cts[i])
            inner.append(a)
            outer.append(b)
            coupled = a * self.ranges.coupling
            breakaway.append(secondary[i] is not None and b - coupled > BREAKAWAY_THRESHOLD)
        spread = cv.spread_angle_from_counts(primary[3], self._cts[3])
        for m, counts in zip(self._motors, primary, strict=True):
            still = m.last_counts is not None and abs(counts - m.last_counts) <= STILL_COUNTS
            m.unchanged_polls = m.unchanged_polls + 1 if still else 0
            m.last_counts = counts
        angles = [*inner, spread]
        for i, m in enumerate(self._motors):
            m.status = self._status(i, m, angles[i])
        self._state = HandState(
            inner=np.array(inner),
            outer=np.array(outer),
            spread=spread,
            status=tuple(m.status for m in self._motors),  # type: ignore[arg-type]
            breakaway=tuple(breakaway),  # type: ignore[arg-type]
        )

    def update_modes(self, modes: Sequence[int | None]) -> None:
        """Take the pucks' MODE values (None where a puck did not answer)."""
        for m, mode in zip(self._motors, modes, strict=True):
            if mode is not None:
                m.puck_mode = mode
                if mode == pr.MotorMode.TRAPEZOIDAL:
                    m.seen_moving = True
            m.polls_since_command += 1
        self._advance_initialization()

    # ----------------------------------------------------------- internals

    def _apply(self, applied: HandCommand, force: bool) -> None:
        queued = False
        for i, mode in enumerate(applied.mode):
            m = self._motors[i]
            key = (
                mode,
                float(applied.value[i]),
                float(applied.max_velocity[i]),
                float(applied.max_torque[i]),
            )
            busy = m.status in (FingerStatus.MOVING, FingerStatus.REACHED)
            if not force and key == m.sent and busy:
                continue  # the pucks already run this; resending would restart a move
            if not force and busy and m.sent is not None and key[:3] == m.sent[:3]:
                # the same move with a new torque limit (the strain governor): MT alone;
                # E and MODE again would restart the move and its stall judgement
                mt = self._mt(i, key[3])
                queue = self._pending[i]
                if any(prop == pr.MotorProp.MT for prop, _ in queue):
                    self._pending[i] = [(prop, mt if prop == pr.MotorProp.MT else v) for prop, v in queue]
                else:
                    queue.append((pr.MotorProp.MT, mt))
                    self._limit_only[i] = len(queue) == 1
                m.sent = key
                continue
            self._limit_only[i] = False
            self._pending[i] = self._writes(i, *key)
            m.mode, m.value, m.sent = mode, key[1], key
            m.polls_since_command, m.seen_moving, m.unchanged_polls = 0, False, 0
            queued = True
        if queued:
            self._hi_stage = 0  # a new command supersedes a running initialization

    def _writes(
        self, i: int, mode: HandMode, value: float, speed: float, torque: float
    ) -> list[tuple[int, int]]:
        cts, ipnm = self._cts[i], self._ipnm[i]
        mt = self._mt(i, torque)
        P = pr.MotorProp
        if mode is HandMode.POSITION:
            # MV of 0 would leave the move hanging; 1 count/ms is the slowest there is.
            mv = max(1, round(cv.hand_velocity_to_puck(speed, i, cts)))
            end = round(cv.hand_angle_to_counts(value, i, cts))
            return [(P.MT, mt), (P.MV, mv), (P.E, end), (P.MODE, pr.MotorMode.TRAPEZOIDAL)]
        if mode is HandMode.VELOCITY:
            v = round(cv.hand_velocity_to_puck(value, i, cts))
            return [(P.MT, mt), (P.V, v), (P.MODE, pr.MotorMode.VELOCITY)]
        if mode is HandMode.TORQUE:
            t = round(cv.hand_torque_to_puck(value, i, ipnm))
            return [(P.MT, mt), (P.T, t), (P.MODE, pr.MotorMode.TORQUE)]
        return [(P.MODE, pr.MotorMode.IDLE)]

    def _mt(self, i: int, torque: float) -> int:
        """The MT (torque limit) property of motor i for `torque` [N m]."""
        return int(min(pr.MAX_PUCK_TORQUE, math.floor(cv.hand_torque_to_puck(torque, i, self._ipnm[i]))))

    def _status(self, i: int, m: _Motor, angle: float) -> FingerStatus:
        if self._initializing(i):
            return FingerStatus.MOVING
        if m.mode is HandMode.IDLE:
            return FingerStatus.IDLE
        if m.mode is HandMode.POSITION:
            far = abs(angle - m.value) > REACHED_TOLERANCE
            moving = m.puck_mode == pr.MotorMode.TRAPEZOIDAL
            if not (m.seen_moving or m.polls_since_command >= SETTLE_POLLS):
                return FingerStatus.MOVING
            if moving:
                stalled = far and m.unchanged_polls >= STALL_POLLS
                return FingerStatus.STALLED if stalled else FingerStatus.MOVING
            return FingerStatus.STALLED if far else FingerStatus.REACHED
        stalled = m.value != 0.0 and m.unchanged_polls >= STALL_POLLS
        return FingerStatus.STALLED if stalled else FingerStatus.MOVING

    def _initializing(self, i: int) -> bool:
        return (self._hi_stage == 1 and i < N_FINGERS) or (self._hi_stage == 2 and i == 3)

    def _advance_initialization(self) -> None:
        if self._hi_stage == 0:
            return
        self._hi_polls += 1
        which = range(N_FINGERS) if self._hi_stage == 1 else (3,)
        done = self._hi_polls >= SETTLE_POLLS and all(
            self._motors[i].puck_mode in _DONE_MODES for i in which
        )
        if not done:
            return
        if self._hi_stage == 1:
            self._pending[3] = [(pr.MotorProp.CMD, pr.HAND_CMD_HI)]
            self._motors[3] = _Motor(last_counts=self._motors[3].last_counts)
            self._hi_stage, self._hi_polls = 2, 0
        else:
            self._hi_stage = 0


def _same(a: HandCommand, b: HandCommand) -> bool:
    return (
        a.mode == b.mode
        and np.array_equal(a.value, b.value)
        and np.array_equal(a.max_velocity, b.max_velocity)
        and np.array_equal(a.max_torque, b.max_torque)
    )
