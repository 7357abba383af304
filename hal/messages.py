"""Wire messages: the state the driver publishes and the command it applies.

Both are msgpack maps carrying a schema version ``v``. Decoding checks every
field and raises `MessageError` naming the first one that is wrong, so a bad
message never turns into a half-built command. Requests and replies of the
queryables are msgpack maps too, or JSON text when the request was JSON.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from enum import Enum
from typing import Any

import msgpack
import numpy as np

from ._values import trusted
from .arm import N_JOINTS, ArmCommand, ArmState
from .driver import RobotState
from .errors import MessageError
from .force_torque import Wrench
from .hand import N_FINGERS, N_MOTORS, FingerStatus, HandCommand, HandMode, HandState
from .strain import RAW_MAX, RAW_MIN, StrainReading

SCHEMA_VERSION = 1
#: Largest joint velocity a command's `dq` may carry [rad/s]: 4x the driver's trip.
MAX_DQ_REF = 10.0
#: Largest joint acceleration a joint reference may carry [rad/s^2]: the WAM's joints
#: reach their 2.5 rad/s trip from rest within 25 ms at it.
MAX_DDQ_REF = 100.0
#: Largest message the codecs accept [bytes]; a state is about 600 bytes.
MAX_MESSAGE_BYTES = 1 << 20


class Mode(str, Enum):
    """Driver lifecycle as seen on the wire."""

    IDLE = "idle"  # configured, not commanding; brakes/PD hold in the sim
    ACTIVE = "active"  # applying the controller's commands
    HOLD = "hold"  # safe hold: measured position under gravity compensation
    ESTOP = "estop"  # latched emergency stop
    FAULT = "fault"  # a device failed; needs a re-arm


@dataclass(frozen=True)
class StateMsg:
    seq: int
    mode: Mode
    robot: RobotState
    reason: str = ""  # why HOLD/ESTOP/FAULT
    cmd_seq: int = -1  # seq of the last command applied
    missed: int = 0  # ticks without a fresh command since start
    clamped: int = 0  # commands clamped by the driver's limits since start
    #: the driver's control period [s] (0: not said) and how many of them pass between
    #: two published states: the controller's period is ``every * period``
    period: float = 0.0
    every: int = 1

    @property
    def t(self) -> float:
        return self.robot.t


@dataclass(frozen=True)
class JointReference:
    """A joint reference for the driver's joint servo (`runtime.joint_servo`), at the
    time of the state the command answers: the servo carries it forward in time
    (constant acceleration) and tracks it with the model's computed torque and these
    gains, every driver period until the next one comes.

    Attributes (7 values each):
        q: joint angles [rad]; dq: joint velocities [rad/s]; ddq: accelerations [rad/s^2].
        kp: stiffness [N m/rad] (0: a velocity servo); kd: damping [N m s/rad].
    """

    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    kp: np.ndarray
    kd: np.ndarray

    def __post_init__(self) -> None:
        rows = []  # the checks on plain floats: one conversion each, not numpy's per-call cost
        for name in ("q", "dq", "ddq", "kp", "kd"):
            v = getattr(self, name)
            if np.shape(v) != (N_JOINTS,):
                raise ValueError(f"JointReference.{name}: expected {N_JOINTS} finite values")
            row = v.tolist() if isinstance(v, np.ndarray) else list(v)
            if not all(map(math.isfinite, row)):
                raise ValueError(f"JointReference.{name}: expected {N_JOINTS} finite values")
            rows.append(row)
        _, dq, ddq, kp, kd = rows
        if min(kp) < 0 or min(kd) < 0:
            raise ValueError("JointReference: kp and kd must be >= 0")
        if max(map(abs, dq)) > MAX_DQ_REF:
            raise ValueError(f"JointReference.dq: joint velocities beyond +-{MAX_DQ_REF:g} rad/s")
        if max(map(abs, ddq)) > MAX_DDQ_REF:
            raise ValueError(f"JointReference.ddq: accelerations beyond +-{MAX_DDQ_REF:g} rad/s^2")

    def to_map(self) -> dict[str, list[float]]:
        return {"q": self.q.tolist(), "dq": self.dq.tolist(), "ddq": self.ddq.tolist(),
                "kp": self.kp.tolist(), "kd": self.kd.tolist()}


@dataclass(frozen=True)
class CommandMsg:
    """A command answering state `seq`.

    `damping` and `dq_ref` (optional, both or neither): `arm.tau` contains the
    velocity feedback ``-damping * dq_ref`` computed from the measured joint
    velocities `dq_ref` of that state. The driver refreshes that term on every
    tick with its newest measurement, ``tau + damping (dq_ref - dq_now)``, so a
    command that arrives late, or is held over a missed tick, still damps the
    arm with the velocity it has now, not the one it had when the command was
    computed (a delayed velocity loop on the light wrist joints oscillates).
    With a fresh command ``dq_now == dq_ref`` and the torque is applied as sent.

    `servo` (instead of `damping` and `dq_ref`): a joint reference the driver's joint
    servo tracks every period until the next command; `arm.tau` is then the torque
    beyond the robot's model (a held payload's weight), added to the servo's.
    """

    seq: int  # the state seq this command answers
    arm: ArmCommand
    hand: HandCommand
    sent_wall: float = 0.0  # sender's wall clock, for latency measurement
    extra: dict[str, Any] = field(default_factory=dict)
    damping: np.ndarray | None = None  # joint velocity feedback gains in arm.tau [N m s/rad]
    dq_ref: np.ndarray | None = None  # the joint velocities that feedback used [rad/s]
    servo: JointReference | None = None

    def __post_init__(self) -> None:
        if (self.damping is None) != (self.dq_ref is None):
            raise ValueError("CommandMsg: damping and dq_ref go together (both or neither)")
        if self.servo is not None and self.damping is not None:
            raise ValueError("CommandMsg: a joint reference (servo) carries its own damping: no damping/dq_ref")
        if self.damping is not None and self.dq_ref is not None and not (
                np.shape(self.damping) == np.shape(self.dq_ref) == (N_JOINTS,)):
            raise ValueError(f"CommandMsg: damping and dq_ref need {N_JOINTS} values each")


# ---------------------------------------------------------------- encoding


def _pack(obj: Any) -> bytes:
    out: bytes = msgpack.packb(obj, use_bin_type=True)
    return out


def encode_state(msg: StateMsg) -> bytes:
    r = msg.robot
    return _pack(
        {
            "v": SCHEMA_VERSION,
            "seq": msg.seq,
            "t": r.t,
            "mode": msg.mode.value,
            "reason": msg.reason,
            "cmd_seq": msg.cmd_seq,
            "missed": msg.missed,
            "clamped": msg.clamped,
            "arm": {"q": r.arm.q.tolist(), "dq": r.arm.dq.tolist(), "tau": r.arm.tau.tolist()},
            "hand": {
                "inner": r.hand.inner.tolist(),
                "outer": r.hand.outer.tolist(),
                "spread": r.hand.spread,
                "strain": list(r.strain.raw),
                "breakaway": list(r.hand.breakaway),
                "status": [int(s) for s in r.hand.status],
            },
            "ft": {"force": r.ft.force.tolist(), "torque": r.ft.torque.tolist()},
            "period": msg.period,
            "every": msg.every,
        }
    )


def _arm_body(msg: CommandMsg) -> dict[str, Any]:
    arm: dict[str, Any] = {"tau": msg.arm.tau.tolist()}
    if msg.damping is not None and msg.dq_ref is not None:
        arm["kd"] = msg.damping.tolist()
        arm["dq"] = msg.dq_ref.tolist()
    if msg.servo is not None:
        arm["servo"] = msg.servo.to_map()
    return arm


def encode_command(msg: CommandMsg) -> bytes:
    h = msg.hand
    body = {
        "v": SCHEMA_VERSION,
        "seq": msg.seq,
        "sent_wall": msg.sent_wall,
        "arm": _arm_body(msg),
        "hand": {
            "mode": [int(m) for m in h.mode],
            "value": h.value.tolist(),
            "max_velocity": h.max_velocity.tolist(),
            "max_torque": h.max_torque.tolist(),
        },
    }
    if msg.extra:
        body["extra"] = msg.extra
    return _pack(body)


# ---------------------------------------------------------------- decoding


def unpack(payload: bytes, what: str) -> dict[str, Any]:
    """msgpack bytes -> dict, or MessageError naming `what`."""
    if len(payload) > MAX_MESSAGE_BYTES:
        raise MessageError(f"{what}: message of {len(payload)} bytes exceeds {MAX_MESSAGE_BYTES}")
    try:
        obj = msgpack.unpackb(payload, raw=False, strict_map_key=True)
    except Exception as exc:  # msgpack raises several unrelated types
        raise MessageError(f"{what}: not a msgpack message ({type(exc).__name__}: {exc})") from None
    if not isinstance(obj, dict):
        raise MessageError(f"{what}: expected a map, got {type(obj).__name__}")
    return obj


def field_of(d: dict[str, Any], key: str, path: str) -> Any:
    if key not in d:
        raise MessageError(f"{path}.{key}: missing")
    return d[key]


def as_map(v: Any, path: str) -> dict[str, Any]:
    if not isinstance(v, dict):
        raise MessageError(f"{path}: expected a map, got {type(v).__name__}")
    return v


def as_int(v: Any, path: str, lo: int | None = None, hi: int | None = None) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise MessageError(f"{path}: expected an integer, got {type(v).__name__}")
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        raise MessageError(f"{path}: {v} outside {lo}..{hi}")
    return v


def as_float(v: Any, path: str, lo: float | None = None, hi: float | None = None) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise MessageError(f"{path}: expected a number, got {type(v).__name__}")
    f = float(v)
    if not math.isfinite(f):
        raise MessageError(f"{path}: must be finite, got {v!r}")
    if (lo is not None and f < lo) or (hi is not None and f > hi):
        raise MessageError(f"{path}: {f} outside [{lo}, {hi}]")
    return f


#: The enum members by value (their values are 0..3, in order).
_STATUSES = tuple(FingerStatus)
_MODES = tuple(HandMode)
assert [m.value for m in _STATUSES] == [m.value for m in _MODES] == [0, 1, 2, 3]

_NUMBER_TYPES = frozenset((float, int))
_INT_TYPES = frozenset((int,))


def as_vector(v: Any, n: int, path: str) -> np.ndarray:
    if not isinstance(v, (list, tuple)):
        raise MessageError(f"{path}: expected a list of {n} numbers, got {type(v).__name__}")
    if len(v) != n:
        raise MessageError(f"{path}: expected {n} numbers, got {len(v)}")
    # one pass for the types (bool is not a number here), one for finiteness; the
    # per-element path below only runs to name the first bad element
    if _NUMBER_TYPES.issuperset(map(type, v)) and all(map(math.isfinite, v)):
        arr = np.array(v, dtype=np.float64)
    else:
        arr = np.array([as_float(x, f"{path}[{i}]") for i, x in enumerate(v)])
    arr.setflags(write=False)  # a frozen vector: the HAL types take it without a copy
    return arr


def as_ints(v: Any, path: str, lo: int, hi: int) -> list[int]:
    """A list of integers in lo..hi; the error names the first bad element."""
    if (isinstance(v, (list, tuple)) and v and _INT_TYPES.issuperset(map(type, v))
            and lo <= min(v) and max(v) <= hi):
        return list(v)
    return [as_int(x, f"{path}[{i}]", lo, hi) for i, x in enumerate(v)]


def _check_version(d: dict[str, Any], what: str) -> None:
    v = as_int(field_of(d, "v", what), f"{what}.v")
    if v != SCHEMA_VERSION:
        raise MessageError(f"{what}.v: schema version {v} not supported (this is {SCHEMA_VERSION})")


def decode_state(payload: bytes) -> StateMsg:
    d = unpack(payload, "state")
    msg = _state_fast(d)
    return msg if msg is not None else _state_checked(d)


_MODE_BY_VALUE = {m.value: m for m in Mode}
_F64 = np.float64


def _frozen_array(v: list[Any]) -> np.ndarray:
    arr = np.array(v, dtype=_F64)
    arr.setflags(write=False)
    return arr


def _ints_in(v: Any, n: int, lo: int, hi: int) -> bool:
    """`v` is a list of `n` ints (not bools) in lo..hi."""
    return (type(v) is list and len(v) == n and _INT_TYPES.issuperset(map(type, v))
            and lo <= min(v) and max(v) <= hi)


def _state_fast(d: dict[str, Any]) -> StateMsg | None:
    """The state of a well-formed map (every field present, of its type and size,
    finite), checked in a few passes over all its fields at once; None for anything
    else, which `_state_checked` decodes or names the first wrong field of. The same
    values as `_state_checked`'s."""
    try:
        v, arm, hand, ft = d["v"], d["arm"], d["hand"], d["ft"]
        if (type(v) is not int or v != SCHEMA_VERSION or type(arm) is not dict or type(hand) is not dict
                or type(ft) is not dict):
            return None
        mode = _MODE_BY_VALUE.get(d["mode"])
        q, dq, tau = arm["q"], arm["dq"], arm["tau"]
        inner, outer, spread = hand["inner"], hand["outer"], hand["spread"]
        force, torque, t = ft["force"], ft["torque"], d["t"]
        strain, status, breakaway = hand["strain"], hand["status"], hand["breakaway"]
        seq = d["seq"]
        reason, cmd_seq = d.get("reason", ""), d.get("cmd_seq", -1)
        missed, clamped = d.get("missed", 0), d.get("clamped", 0)
        period, every = d.get("period", 0.0), d.get("every", 1)
    except (KeyError, TypeError):  # a missing field, an unhashable mode
        return None
    if mode is None:
        return None
    for x, n in ((q, N_JOINTS), (dq, N_JOINTS), (tau, N_JOINTS), (inner, N_FINGERS), (outer, N_FINGERS),
                 (force, 3), (torque, 3)):
        if type(x) is not list or len(x) != n:
            return None
    flat = [*q, *dq, *tau, *inner, *outer, *force, *torque, t, spread, period]
    if not (_NUMBER_TYPES.issuperset(map(type, flat)) and all(map(math.isfinite, flat))) or period < 0:
        return None
    if not (_ints_in(strain, N_FINGERS, RAW_MIN, RAW_MAX) and _ints_in(status, N_MOTORS, 0, 3)
            and type(breakaway) is list and len(breakaway) == N_FINGERS
            and all(type(b) is bool for b in breakaway)):
        return None
    if type(reason) is not str:
        return None
    for x, lo in ((seq, 0), (cmd_seq, None), (missed, 0), (clamped, 0), (every, 1)):
        if type(x) is not int or (lo is not None and x < lo):
            return None
    robot = trusted(
        RobotState,
        t=float(t),
        arm=ArmState.trusted(q=_frozen_array(q), dq=_frozen_array(dq), tau=_frozen_array(tau)),
        hand=HandState.trusted(inner=_frozen_array(inner), outer=_frozen_array(outer), spread=float(spread),
                               status=tuple(map(_STATUSES.__getitem__, status)), breakaway=tuple(breakaway)),
        strain=StrainReading.trusted(raw=tuple(strain)),  # type: ignore[arg-type]
        ft=Wrench.trusted(force=_frozen_array(force), torque=_frozen_array(torque)),
    )
    return trusted(StateMsg, seq=seq, mode=mode, robot=robot, reason=reason, cmd_seq=cmd_seq,
                   missed=missed, clamped=clamped, period=float(period), every=every)


def _state_checked(d: dict[str, Any]) -> StateMsg:
    """`decode_state` field by field, the first wrong one named."""
    _check_version(d, "state")
    arm = as_map(field_of(d, "arm", "state"), "state.arm")
    hand = as_map(field_of(d, "hand", "state"), "state.hand")
    ft = as_map(field_of(d, "ft", "state"), "state.ft")
    mode_s = field_of(d, "mode", "state")
    try:
        mode = Mode(mode_s)
    except ValueError:
        raise MessageError(
            f"state.mode: {mode_s!r} is not one of {[m.value for m in Mode]}"
        ) from None
    strain = as_ints(field_of(hand, "strain", "state.hand"), "state.hand.strain", RAW_MIN, RAW_MAX)
    status = as_ints(field_of(hand, "status", "state.hand"), "state.hand.status", 0, 3)
    try:
        robot = _robot_state(d, arm, hand, ft, strain, status)
    except MessageError:
        raise
    except (TypeError, ValueError) as exc:  # a HAL type refused a field (length, type)
        raise MessageError(f"state.hand: {exc}") from None
    return _state_msg(d, mode, robot)


def _robot_state(d: dict[str, Any], arm: dict[str, Any], hand: dict[str, Any], ft: dict[str, Any],
                 strain: Any, status: Any) -> RobotState:
    """The HAL values of a state's fields. `as_vector`, `as_float` and `as_ints` check
    and freeze them as the HAL constructors would, so the values are built `trusted`
    (not checked twice); the lengths the constructors check are checked here, with
    their words (a ValueError, which `decode_state` names)."""
    t = as_float(field_of(d, "t", "state"), "state.t")
    q = as_vector(field_of(arm, "q", "state.arm"), N_JOINTS, "state.arm.q")
    dq = as_vector(field_of(arm, "dq", "state.arm"), N_JOINTS, "state.arm.dq")
    tau = as_vector(field_of(arm, "tau", "state.arm"), N_JOINTS, "state.arm.tau")
    inner = as_vector(field_of(hand, "inner", "state.hand"), N_FINGERS, "state.hand.inner")
    outer = as_vector(field_of(hand, "outer", "state.hand"), N_FINGERS, "state.hand.outer")
    spread = as_float(field_of(hand, "spread", "state.hand"), "state.hand.spread")
    breakaway = tuple(map(bool, field_of(hand, "breakaway", "state.hand")))
    if len(status) != N_MOTORS:
        raise ValueError(f"hand.status: expected {N_MOTORS} values, got {len(status)}")
    if len(breakaway) != N_FINGERS:
        raise ValueError(f"hand.breakaway: expected {N_FINGERS} flags")
    if len(strain) != N_FINGERS:
        raise ValueError(f"hand.strain: expected {N_FINGERS} values, got {len(strain)}")
    return RobotState(
        t=t,
        arm=ArmState.trusted(q=q, dq=dq, tau=tau),
        hand=HandState.trusted(
            inner=inner,
            outer=outer,
            spread=spread,
            status=tuple(map(_STATUSES.__getitem__, status)),  # as_ints: 0..3
            breakaway=breakaway,
        ),
        strain=StrainReading.trusted(raw=tuple(strain)),
        ft=Wrench.trusted(
            force=as_vector(field_of(ft, "force", "state.ft"), 3, "state.ft.force"),
            torque=as_vector(field_of(ft, "torque", "state.ft"), 3, "state.ft.torque"),
        ),
    )


def _state_msg(d: dict[str, Any], mode: Any, robot: RobotState) -> StateMsg:
    return StateMsg(
        seq=as_int(field_of(d, "seq", "state"), "state.seq", 0),
        mode=mode,
        robot=robot,
        reason=str(d.get("reason", "")),
        cmd_seq=as_int(d.get("cmd_seq", -1), "state.cmd_seq"),
        missed=as_int(d.get("missed", 0), "state.missed", 0),
        clamped=as_int(d.get("clamped", 0), "state.clamped", 0),
        period=as_float(d.get("period", 0.0), "state.period", 0.0),
        every=as_int(d.get("every", 1), "state.every", 1),
    )


def decode_command(payload: bytes) -> CommandMsg:
    """Decode and check a command. Limits are not applied here (the driver does that)."""
    return command_from_map(unpack(payload, "command"))


def command_from_map(d: dict[str, Any]) -> CommandMsg:
    """`decode_command` of a payload already unpacked (by `unpack`, or msgpack with the same options)."""
    msg = _command_fast(d)
    return msg if msg is not None else _command_checked(d)


def _command_fast(d: dict[str, Any]) -> CommandMsg | None:
    """The command of a well-formed map, checked in a few passes over its fields at
    once (as `_state_fast`); None for anything else, for `_command_checked`."""
    if type(d) is not dict:
        return None
    try:
        v, arm, hand, seq = d["v"], d["arm"], d["hand"], d["seq"]
        if type(v) is not int or v != SCHEMA_VERSION or type(arm) is not dict or type(hand) is not dict:
            return None
        modes, value, mv, mt = hand["mode"], hand["value"], hand["max_velocity"], hand["max_torque"]
        tau = arm["tau"]
    except KeyError:
        return None
    sent_wall = d.get("sent_wall", 0.0)
    extra = d.get("extra", {})
    if "servo" in arm:
        return None  # a joint reference: `_command_checked` decodes and names its fields
    damped = "kd" in arm or "dq" in arm
    kd = arm.get("kd") if damped else None
    dq = arm.get("dq") if damped else None
    if type(seq) is not int or seq < 0 or not _ints_in(modes, N_MOTORS, 0, 3):
        return None
    vectors = [(tau, N_JOINTS), (value, N_MOTORS), (mv, N_MOTORS), (mt, N_MOTORS)]
    if damped:
        vectors += [(kd, N_JOINTS), (dq, N_JOINTS)]
    flat: list[Any] = [sent_wall]
    for x, n in vectors:
        if type(x) is not list or len(x) != n:
            return None
        flat += x
    if not (_NUMBER_TYPES.issuperset(map(type, flat)) and all(map(math.isfinite, flat))):
        return None
    if min(mv) < 0 or min(mt) < 0:
        return None
    damping = dq_ref = None
    if damped:
        if min(kd) < 0 or max(map(abs, dq)) > MAX_DQ_REF:
            return None
        damping, dq_ref = _frozen_array(kd), _frozen_array(dq)
    return trusted(
        CommandMsg,
        seq=seq,
        arm=ArmCommand.trusted(tau=_frozen_array(tau)),
        hand=HandCommand.trusted(mode=tuple(map(_MODES.__getitem__, modes)), value=_frozen_array(value),
                                 max_velocity=_frozen_array(mv), max_torque=_frozen_array(mt)),
        sent_wall=float(sent_wall),
        extra=extra if isinstance(extra, dict) else {},
        damping=damping,
        dq_ref=dq_ref,
    )


def _command_checked(d: dict[str, Any]) -> CommandMsg:
    """`command_from_map` field by field, the first wrong one named."""
    _check_version(d, "command")
    arm = as_map(field_of(d, "arm", "command"), "command.arm")
    hand = as_map(field_of(d, "hand", "command"), "command.hand")
    modes_raw = field_of(hand, "mode", "command.hand")
    if not isinstance(modes_raw, (list, tuple)) or len(modes_raw) != N_MOTORS:
        raise MessageError(f"command.hand.mode: expected {N_MOTORS} modes (0..3)")
    modes = as_ints(modes_raw, "command.hand.mode", 0, 3)
    mv = as_vector(field_of(hand, "max_velocity", "command.hand"), N_MOTORS, "command.hand.max_velocity")
    mt = as_vector(field_of(hand, "max_torque", "command.hand"), N_MOTORS, "command.hand.max_torque")
    if min(mv.tolist()) < 0:
        raise MessageError("command.hand.max_velocity: must be >= 0")
    if min(mt.tolist()) < 0:
        raise MessageError("command.hand.max_torque: must be >= 0")
    extra = d.get("extra", {})
    damping = dq_ref = None
    if "kd" in arm or "dq" in arm:
        damping = as_vector(field_of(arm, "kd", "command.arm"), N_JOINTS, "command.arm.kd")
        dq_ref = as_vector(field_of(arm, "dq", "command.arm"), N_JOINTS, "command.arm.dq")
        if min(damping.tolist()) < 0:
            raise MessageError("command.arm.kd: must be >= 0")
        if max(map(abs, dq_ref.tolist())) > MAX_DQ_REF:
            raise MessageError(f"command.arm.dq: joint velocities beyond +-{MAX_DQ_REF:g} rad/s")
    servo = None
    if "servo" in arm:
        if damping is not None:
            raise MessageError("command.arm: a servo reference carries its own kd; no kd/dq beside it")
        s = as_map(arm["servo"], "command.arm.servo")
        vec = {k: as_vector(field_of(s, k, "command.arm.servo"), N_JOINTS, f"command.arm.servo.{k}")
               for k in ("q", "dq", "ddq", "kp", "kd")}
        for k in ("kp", "kd"):
            if min(vec[k].tolist()) < 0:
                raise MessageError(f"command.arm.servo.{k}: must be >= 0")
        if max(map(abs, vec["dq"].tolist())) > MAX_DQ_REF:
            raise MessageError(f"command.arm.servo.dq: joint velocities beyond +-{MAX_DQ_REF:g} rad/s")
        if max(map(abs, vec["ddq"].tolist())) > MAX_DDQ_REF:
            raise MessageError(f"command.arm.servo.ddq: accelerations beyond +-{MAX_DDQ_REF:g} rad/s^2")
        servo = trusted(JointReference, **vec)
    # checked here as the HAL constructors would: built `trusted`, not checked twice
    return CommandMsg(
        seq=as_int(field_of(d, "seq", "command"), "command.seq", 0),
        arm=ArmCommand.trusted(
            tau=as_vector(field_of(arm, "tau", "command.arm"), N_JOINTS, "command.arm.tau")
        ),
        hand=HandCommand.trusted(
            mode=tuple(map(_MODES.__getitem__, modes)),  # as_ints: 0..3
            value=as_vector(field_of(hand, "value", "command.hand"), N_MOTORS, "command.hand.value"),
            max_velocity=mv,
            max_torque=mt,
        ),
        sent_wall=as_float(d.get("sent_wall", 0.0), "command.sent_wall"),
        extra=extra if isinstance(extra, dict) else {},
        damping=damping,
        dq_ref=dq_ref,
        servo=servo,
    )


# ------------------------------------------------- queryable requests/replies


def _json_safe(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _json_safe(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, Enum):
        return obj.value
    return obj


def decode_request(payload: bytes, what: str) -> tuple[dict[str, Any], bool]:
    """A query payload -> (map, is_json). Empty payload = {}.

    JSON is recognised from the text itself (a client such as zenoh-cli may send
    JSON without an encoding), otherwise msgpack.
    """
    if len(payload) == 0:
        return {}, False
    if len(payload) > MAX_MESSAGE_BYTES:
        raise MessageError(f"{what}: request of {len(payload)} bytes exceeds {MAX_MESSAGE_BYTES}")
    head = payload.lstrip()[:1]
    if head in (b"{", b"[") or payload.strip() in (b"null", b""):
        try:
            obj = json.loads(payload.decode("utf-8"), parse_constant=_reject_constant)
        except MessageError:
            raise
        except Exception as exc:
            raise MessageError(f"{what}: request is neither msgpack nor valid JSON ({exc})") from None
        if obj is None:
            return {}, True
        if not isinstance(obj, dict):
            raise MessageError(f"{what}: expected a JSON object, got {type(obj).__name__}")
        return obj, True
    return unpack(payload, what), False


def _reject_constant(name: str) -> Any:
    raise MessageError(f"request: non-finite number {name} is not allowed")


def encode_reply(obj: dict[str, Any], as_json: bool) -> bytes:
    safe = _json_safe(obj)
    if as_json:
        return json.dumps(safe).encode("utf-8")
    return _pack(safe)


def decode_reply(payload: bytes) -> dict[str, Any]:
    """A reply (msgpack or JSON) -> map."""
    head = payload.lstrip()[:1]
    if head == b"{":
        try:
            obj = json.loads(payload.decode("utf-8"))
            if isinstance(obj, dict):
                return obj
        except Exception:
            pass
    return unpack(payload, "reply")
