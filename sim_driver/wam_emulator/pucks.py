"""The emulated WAM's CAN nodes as property stores: what each answers and refuses.

A real puck ignores what it does not understand: a property it has not, a
write to a value it only reports, a MODE it has not, anything but STAT while
it sleeps in its monitor. Here each such request raises `Refused`, which the
emulator counts and logs and does not answer. The physics behind the live
values (positions, strain, F/T) is the emulator's; these classes hold the
settable state and the rules.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

from grasp_hal.drivers.barrett import protocol as pr

M = pr.MotorProp
S = pr.SafetyProp
F = pr.FtProp

#: Properties a motor puck reports but does not take (factory values, the sensor).
MOTOR_READ_ONLY = frozenset({M.VERS, M.ROLE, M.CTS, M.IPNM, M.SG})
#: Properties a motor puck takes but does not report (commands).
MOTOR_WRITE_ONLY = frozenset({M.CMD})
#: Hand CMD values the BH8-280 pucks run: HI (home), CLOSE, OPEN.
HAND_CMDS = frozenset({pr.HAND_CMD_HI, pr.HAND_CMD_CLOSE, pr.HAND_CMD_OPEN})
#: Firmware versions the emulated nodes report (new enough for protocol's ids).
MOTOR_VERS = 200
SAFETY_VERS = 150
FT_VERS = 100


class Refused(Exception):
    """A request the real node would ignore; the message says why, for the log."""


class SafetyMode(IntEnum):
    """Safety module MODE (libbarrett ``SafetyModule::SafetyMode``)."""

    ESTOP = 0
    IDLE = 1
    ACTIVE = 2


class PendantRefused(Exception):
    """A pendant action the safety module does not take in its present state."""


@dataclass
class MotorPuck:
    """One motor puck (arm 1-7, hand 11-14) with libbarrett's property ids."""

    node: int
    role: int
    ipnm: int
    asleep: bool = False
    props: dict[int, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        hand = self.node in pr.HAND_NODES
        defaults = {
            M.VERS: MOTOR_VERS,
            M.ROLE: self.role,
            M.STAT: pr.PuckStatus.RESET if self.asleep else pr.PuckStatus.READY,
            M.MODE: pr.MotorMode.IDLE,
            M.T: 0,
            M.MT: pr.MAX_PUCK_TORQUE,
            M.V: 0,
            M.MV: 100,
            M.E: 0,
            M.CTS: 4096,
            # the spread holds its position after a move; the fingers' worm gears hold them
            M.HOLD: int(self.node == pr.HAND_NODES[3]),
            M.TSTOP: 50,
            M.IPNM: self.ipnm,
        }
        if hand:
            defaults[M.SG] = 0
        self.props = {**defaults, **self.props}

    @property
    def awake(self) -> bool:
        return self.props[M.STAT] == pr.PuckStatus.READY

    def check_get(self, prop: int) -> None:
        """Raise `Refused` unless the puck answers a GET of `prop` now."""
        if not self.awake and prop != M.STAT:
            raise Refused(f"node {self.node} is asleep in its monitor and answers STAT only")
        if prop not in self.props and prop != M.P or prop in MOTOR_WRITE_ONLY:
            raise Refused(f"node {self.node} has no readable property {prop}")

    def check_set(self, prop: int, value: int) -> None:
        """Raise `Refused` unless the puck takes `prop` = `value` now."""
        if not self.awake and prop != M.STAT:
            raise Refused(f"node {self.node} is asleep in its monitor and takes STAT only")
        if prop in MOTOR_READ_ONLY:
            raise Refused(f"node {self.node}: property {prop} is read-only")
        if prop not in self.props and prop not in (M.P, M.CMD):
            raise Refused(f"node {self.node} has no property {prop}")
        if prop == M.MODE and value not in set(pr.MotorMode):
            raise Refused(f"node {self.node}: MODE {value} is not a motor mode (0..5)")
        if prop == M.STAT and value not in (pr.PuckStatus.RESET, pr.PuckStatus.READY):
            raise Refused(f"node {self.node}: STAT {value} cannot be set (0 resets, 2 wakes)")
        if prop == M.CMD and (self.node not in pr.HAND_NODES or value not in HAND_CMDS):
            raise Refused(f"node {self.node}: CMD {value} is not a command it runs")
        if prop == M.MT and not 0 <= value <= pr.MAX_PUCK_TORQUE:
            raise Refused(f"node {self.node}: MT {value} outside 0..{pr.MAX_PUCK_TORQUE}")


@dataclass
class SafetyModule:
    """Node 10: the WAM's modes, which a person on the pendant moves up and software down.

    ``SafetyModule`` in libbarrett: the module ignores requests to go ESTOP -> IDLE
    or IDLE -> ACTIVE; the pendant's buttons are the methods here.
    """

    zeroed: bool = True
    mode: SafetyMode = SafetyMode.IDLE
    #: The pendant's E-stop button is pressed in (latched) until released.
    button_pressed: bool = False
    ifault: int = 0
    refused_modes: int = 0

    def get(self, prop: int) -> int:
        values = {
            S.VERS: SAFETY_VERS,
            S.ROLE: pr.ROLE_SAFETY,
            S.STAT: pr.PuckStatus.READY,
            S.MODE: int(self.mode),
            S.ZERO: int(self.zeroed),
            S.IFAULT: self.ifault,
        }
        if prop not in values:
            raise Refused(f"safety module has no property {prop}")
        return values[prop]

    def set(self, prop: int, value: int) -> None:
        """A SET from the bus; software may E-stop and may go ACTIVE -> IDLE only."""
        if prop == S.MODE:
            if value not in set(SafetyMode):
                raise Refused(f"safety module: MODE {value} is not ESTOP, IDLE or ACTIVE")
            new = SafetyMode(value)
            if new is SafetyMode.ESTOP or new is self.mode:
                self.mode = new
            elif self.mode is SafetyMode.ACTIVE and new is SafetyMode.IDLE:
                self.mode = new
            else:
                self.refused_modes += 1
                raise Refused(
                    f"safety module: software may not move {self.mode.name} -> {new.name} "
                    f"(a person does, on the pendant)"
                )
        elif prop == S.ZERO and value in (0, 1):
            self.zeroed = bool(value)
        elif prop == S.IFAULT and value >= 0:
            self.ifault = value
        else:
            raise Refused(f"safety module: property {prop} = {value} not taken")

    # ------------------------------------------------------------ pendant

    def press_estop(self) -> None:
        """The red button: ESTOP from any mode, latched until `release_estop`."""
        self.button_pressed = True
        self.mode = SafetyMode.ESTOP

    def release_estop(self) -> None:
        """Twist the button out; the module stays in ESTOP until Shift+Idle."""
        self.button_pressed = False

    def shift_idle(self) -> None:
        """Shift+Idle: ESTOP (button released) or ACTIVE -> IDLE."""
        if self.button_pressed:
            raise PendantRefused("Shift+Idle: the E-stop button is still pressed; release it first")
        self.mode = SafetyMode.IDLE

    def shift_activate(self) -> None:
        """Shift+Activate: IDLE -> ACTIVE (the pucks take torques from now on)."""
        if self.mode is SafetyMode.ESTOP:
            raise PendantRefused("Shift+Activate: the WAM is in ESTOP; press Shift+Idle first")
        self.mode = SafetyMode.ACTIVE


@dataclass
class ForceTorquePuck:
    """Node 8: the wrist F/T sensor; it tares itself and sends raw int16 counts."""

    #: Raw force and torque counts subtracted since the last tare.
    offset: list[int] = field(default_factory=lambda: [0] * 6)
    tares: int = 0

    def get(self, prop: int) -> int:
        values = {
            F.VERS: FT_VERS,
            F.ROLE: pr.ROLE_FORCE,
            F.STAT: pr.PuckStatus.READY,
            F.MODE: 0,
        }
        if prop not in values:
            raise Refused(f"F/T sensor has no property {prop} to report this way")
        return values[prop]

    def check_set(self, prop: int, value: int) -> None:
        if prop != F.FT or value != 0:
            raise Refused(f"F/T sensor: property {prop} = {value} not taken (SET FT 0 tares)")
