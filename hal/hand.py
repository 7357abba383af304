"""The BH8-280 hand: F1, F2, F3 flexion and SPREAD.

Each finger has an inner (proximal) link driven by its motor and an outer
(distal) link coupled to it at 1/3 of the inner angle through the TorqueSwitch;
when the inner link is blocked the clutch breaks away and only the outer link
keeps closing. F1 and F2 rotate symmetrically about the palm by SPREAD; F3 is
fixed opposite them.
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any

import numpy as np

from ._values import FloatArray, frozen_vector, trusted

FINGERS = ("F1", "F2", "F3")
MOTORS = ("F1", "F2", "F3", "SPREAD")
N_FINGERS = 3
N_MOTORS = 4


class FingerStatus(IntEnum):
    """Motion status of a hand motor (OWD's done/moving/stalled)."""

    IDLE = 0
    MOVING = 1
    REACHED = 2
    STALLED = 3


class HandMode(IntEnum):
    """Control mode of a hand motor (the puck modes that matter to a controller)."""

    IDLE = 0
    POSITION = 1  # value: goal angle [rad] (inner link for a finger), at max_velocity
    VELOCITY = 2  # value: inner-link (or spread) speed [rad/s]
    TORQUE = 3  # value: torque at the inner joint (or spread) [N m]


@dataclass(frozen=True)
class HandGeometry:
    """Dimensions of the BH8-280 [m, rad] (Barrett wiki, GraspIt)."""

    knuckle_radius: float = 0.025  # palm centre to each spread (knuckle) axis
    knuckle_to_inner: float = 0.050  # spread axis to the inner joint
    inner_length: float = 0.070
    #: distal joint to the end of the fingertip, along the link. Barrett's DH puts the
    #: fingertip frame 50 mm along the link (A3); the link itself, in the
    #: CAD-derived model of GraspIt (graspit-simulator/graspit,
    #: models/robots/Barrett: the distal link 55 mm long, its mesh link3.iv
    #: reaching 2 mm beyond), ends 57 mm from the joint.
    distal_length: float = 0.057
    distal_offset: float = math.radians(42.0)  # fixed bend of the distal link
    #: the fingertip point (site ``hand/Fi/tip``, the controller's fingertip) sits
    #: this far off the link's axis toward the pad, on the middle of the link's end
    #: face (GraspIt's mesh: at 57 mm the face spans 0.2 mm behind the axis to 7.7 mm
    #: in front; the link is 14 mm thick where its chamfers start, at 55 mm)
    tip_offset: float = 0.00375
    mount_offset: float = 0.060  # wrist flange to the hand base
    palm_offset: float = 0.080  # hand base to the palm surface
    palm_radius: float = 0.045


@dataclass(frozen=True)
class HandRanges:
    """Joint ranges [rad] and motor limits of the BH8-280."""

    inner: tuple[float, float] = (0.0, math.radians(140.0))
    inner_command_max: float = 2.4  # OWD clamps finger goals here
    outer: tuple[float, float] = (0.0, math.radians(48.0))
    spread: tuple[float, float] = (0.0, math.pi)
    finger_speed: float = 2.5  # OWD default [rad/s]
    spread_speed: float = 4.3
    finger_torque: float = 1.8  # at the inner joint [N m]; about 15 N at the fingertip
    spread_torque: float = 1.0
    coupling: float = 1.0 / 3.0  # outer = coupling * inner before breakaway
    #: motor turn per distal-link turn after breakaway, in inner-link units: the motor
    #: drives the distal alone, 93.75:1 against 125:1 to the inner link
    motor_per_distal: float = 93.75 / 125.0


BH280_GEOMETRY = HandGeometry()
BH280_RANGES = HandRanges()

_STATUS_BY_VALUE = {m.value: m for m in FingerStatus}
_MODE_BY_VALUE = {m.value: m for m in HandMode}


def _enum_tuple(cls: type[IntEnum], by_value: dict[int, Any], values: Any) -> tuple[Any, ...]:
    """tuple(cls(v) for v in values), by a dict lookup (an Enum call is slow);
    anything the dict does not know goes through `cls` for its error."""
    try:
        return tuple(map(by_value.__getitem__, values))
    except (KeyError, TypeError):
        return tuple(cls(v) for v in values)


def _finite_scalar(name: str, value: Any) -> float:
    """float(value), or ValueError naming `name` (as `frozen_vector` words it)."""
    if isinstance(value, (float, int)):
        v = float(value)
        if math.isfinite(v):
            return v
        raise ValueError(f"{name}: values must be finite, got {[v]}")
    return float(frozen_vector(name, [value], 1)[0])


@dataclass(frozen=True)
class HandState:
    """Measured hand state.

    Attributes:
        inner: inner-link angles of F1, F2, F3 [rad].
        outer: outer-link angles relative to the inner link [rad].
        spread: spread angle [rad].
        status: motion status of F1, F2, F3, SPREAD.
        breakaway: TorqueSwitch broken away, per finger.
    """

    inner: FloatArray
    outer: FloatArray
    spread: float
    status: tuple[FingerStatus, FingerStatus, FingerStatus, FingerStatus] = (
        FingerStatus.IDLE,
    ) * 4
    breakaway: tuple[bool, bool, bool] = (False, False, False)

    def motor_position(self, ranges: HandRanges = BH280_RANGES) -> FloatArray:
        """Where the finger motors are, in the unit of a POSITION goal (the inner-link
        angle the motor would give without breakaway) [rad].

        Before breakaway it is the inner angle. After it the inner link stays where
        it broke away and the motor has turned on by the distal's advance past its
        coupled angle: a goal from the inner angle alone is then behind the motor,
        and holding or squeezing by it opens the distal link. From the inner angle now
        (the sim's clutch counts from the angle at breakaway: the same while the inner
        link stays where it broke away, lower if it is pushed open after)."""
        inner = np.asarray(self.inner, float)
        past = np.maximum(np.asarray(self.outer, float) - ranges.coupling * inner, 0.0) * ranges.motor_per_distal
        out: FloatArray = np.where(np.asarray(self.breakaway, bool), inner + past, inner)
        return out

    def __post_init__(self) -> None:
        setattr_ = object.__setattr__
        setattr_(self, "inner", frozen_vector("hand.inner", self.inner, N_FINGERS))
        setattr_(self, "outer", frozen_vector("hand.outer", self.outer, N_FINGERS))
        setattr_(self, "spread", _finite_scalar("hand.spread", self.spread))
        if len(self.status) != N_MOTORS:
            raise ValueError(f"hand.status: expected {N_MOTORS} values, got {len(self.status)}")
        setattr_(self, "status", _enum_tuple(FingerStatus, _STATUS_BY_VALUE, self.status))
        if len(self.breakaway) != N_FINGERS:
            raise ValueError(f"hand.breakaway: expected {N_FINGERS} flags")
        setattr_(self, "breakaway", tuple(map(bool, self.breakaway)))

    @classmethod
    def trusted(cls, inner: FloatArray, outer: FloatArray, spread: float,
                status: tuple[FingerStatus, ...], breakaway: tuple[bool, ...]) -> HandState:
        """A HandState of fields already checked and converted (`hal._values.trusted`:
        a float spread, 4 FingerStatus members, 3 bools), not checked again."""
        return trusted(cls, inner=inner, outer=outer, spread=spread, status=status,
                       breakaway=breakaway)


@dataclass(frozen=True)
class HandCommand:
    """A command to the four hand motors (F1, F2, F3, SPREAD).

    Attributes:
        mode: control mode per motor.
        value: goal per motor in the unit of its mode.
        max_velocity: speed limit of POSITION moves [rad/s].
        max_torque: torque limit per motor [N m].
    """

    mode: tuple[HandMode, HandMode, HandMode, HandMode]
    value: FloatArray
    max_velocity: FloatArray = field(default_factory=lambda: np.array([2.5, 2.5, 2.5, 4.3]))
    max_torque: FloatArray = field(default_factory=lambda: np.array([1.8, 1.8, 1.8, 1.0]))

    def __post_init__(self) -> None:
        if len(self.mode) != N_MOTORS:
            raise ValueError(f"hand.mode: expected {N_MOTORS} modes, got {len(self.mode)}")
        object.__setattr__(self, "mode", _enum_tuple(HandMode, _MODE_BY_VALUE, self.mode))
        object.__setattr__(self, "value", frozen_vector("hand.value", self.value, N_MOTORS))
        mv = frozen_vector("hand.max_velocity", self.max_velocity, N_MOTORS)
        mt = frozen_vector("hand.max_torque", self.max_torque, N_MOTORS)
        if min(mv.tolist()) < 0 or min(mt.tolist()) < 0:
            raise ValueError("hand.max_velocity/max_torque: must be >= 0")
        object.__setattr__(self, "max_velocity", mv)
        object.__setattr__(self, "max_torque", mt)

    @classmethod
    def trusted(cls, mode: tuple[HandMode, ...], value: FloatArray, max_velocity: FloatArray,
                max_torque: FloatArray) -> HandCommand:
        """A HandCommand of fields already checked and converted (`hal._values.trusted`:
        4 HandMode members, limits >= 0), not checked again."""
        return trusted(cls, mode=mode, value=value, max_velocity=max_velocity,
                       max_torque=max_torque)

    def same_as(self, other: HandCommand | None) -> bool:
        """The same command, field by field: sending it again changes nothing for the
        hand, or worse, restarts a stalled finger's move (a new move command to a puck)."""
        return other is not None and (self is other or (
            self.mode == other.mode
            # np.array_equal of these finite 4-vectors, without its wrapper
            and self.value.tolist() == other.value.tolist()
            and self.max_velocity.tolist() == other.max_velocity.tolist()
            and self.max_torque.tolist() == other.max_torque.tolist()))

    @classmethod
    def hold(cls, state: HandState) -> HandCommand:
        """Keep every motor where it is (past the inner angle of a finger that broke
        away: `HandState.motor_position`)."""
        return cls(
            mode=(HandMode.POSITION,) * 4,
            value=np.array([*state.motor_position(), state.spread]),
        )


class Hand(abc.ABC):
    """A multi-fingered hand with position, velocity and torque modes."""

    geometry: HandGeometry
    ranges: HandRanges

    @abc.abstractmethod
    def read_state(self) -> HandState:
        """The newest measured state."""

    @abc.abstractmethod
    def command(self, command: HandCommand) -> HandCommand:
        """Apply a command; returns what was applied after clamping to the ranges.

        Raises:
            NotActiveError: the driver is not ACTIVE.
        """
