"""libbarrett's CAN protocol: ids, property numbers and payload layouts.

Pure functions on ints and bytes; no I/O. Every number here is libbarrett's
(BarrettTechnology/libbarrett), cited where it is defined:

- CAN ids (11 bits): ``include/barrett/products/puck.h`` (``NODE_ID_WIDTH``,
  ``GROUP_MASK``, ``FROM_MASK``, ``TO_MASK``, ``encodeBusId``, ``nodeId2BusId``).
- Group ids: ``include/barrett/products/puck_group.h`` (``BroadcastGroup``,
  ``FeedbackGroup``).
- Property ids: ``src/products/property_list.cpp`` (generated from the puck
  firmware's ``PARSE.H``; they depend on puck type and firmware version).
- Payloads: ``include/barrett/products/detail/puck-inl.h`` (get/set),
  ``src/products/puck.cpp`` (``StandardParser``), ``src/products/motor_puck.cpp``
  (``sendPackedTorques``), ``include/barrett/products/detail/motor_puck-inl.h``
  (``twentyTwoBit2``, ``CombinedPositionParser``),
  ``src/products/force_torque_sensor.cpp`` (``twoByte2int``).
"""

from __future__ import annotations

from collections.abc import Sequence
from enum import IntEnum

from grasp_hal.hal.errors import MessageError

# ----------------------------------------------------------------- CAN ids

#: The control PC's node id (puck.h ``HOST_ID``).
HOST_ID = 0
NODE_ID_WIDTH = 5
NODE_ID_MASK = 0x1F
#: Set in a "to" field that names a group rather than a node.
GROUP_MASK = 0x400
FROM_MASK = 0x3E0
TO_MASK = 0x41F
#: First payload byte: bit 7 set for SET (and for replies), low 7 bits the property.
SET_MASK = 0x80
PROPERTY_MASK = 0x7F
#: Largest standard (11-bit) CAN id.
CAN_SFF_MASK = 0x7FF

# Node ids on the WAM's bus (libbarrett ``ProductManager``; robot-facts.md).
ARM_NODES: tuple[int, ...] = (1, 2, 3, 4, 5, 6, 7)
FT_NODE = 8
SAFETY_NODE = 10
HAND_NODES: tuple[int, ...] = (11, 12, 13, 14)  # F1, F2, F3, SPREAD


class Group(IntEnum):
    """Group addresses (puck_group.h), with ``GROUP_MASK`` already set."""

    WHOLE_BUS = GROUP_MASK | 0  # every puck but the safety module
    LOWER_WAM = GROUP_MASK | 1  # packed-torque group, pucks 1-4
    UPPER_WAM = GROUP_MASK | 2  # packed-torque group, pucks 5-7
    WAM = GROUP_MASK | 4  # pucks 1-7
    HAND = GROUP_MASK | 5  # pucks 11-14
    # Where pucks send their replies ("feedback groups"):
    MOTOR_POSITION = GROUP_MASK | 3  # replies to a GET of P
    OTHER = GROUP_MASK | 6  # replies to a GET of any other property
    SECONDARY_POSITION = GROUP_MASK | 7
    FT_FORCE = GROUP_MASK | 10
    FT_TORQUE = GROUP_MASK | 11
    FT_ACCEL = GROUP_MASK | 12


#: Pucks per packed-torque message (motor_puck.h ``PUCKS_PER_TORQUE_GROUP``).
PUCKS_PER_TORQUE_GROUP = 4
#: A packed torque is 14-bit signed; libbarrett saturates to +-8191
#: (motor_puck.h ``MAX_PUCK_TORQUE``).
MAX_PUCK_TORQUE = 8191


# ------------------------------------------------------------ property ids


class MotorProp(IntEnum):
    """Property ids of a motor puck (arm pucks 1-7, hand pucks 11-14).

    ``PL_Motor`` in property_list.cpp for firmware ``VERS >= 145`` (identical in
    the 145, 168 and 175 tables for every property here). ``T`` is ``TORQ``'s
    synonym and ``P`` is ``AP``'s (property_list.py ``PROP_SYNONYMS``).
    """

    VERS = 0
    ROLE = 1
    STAT = 5
    MODE = 8
    SG = 25  # fingertip strain gauge (hand pucks with the RO_Strain option)
    CMD = 29
    T = 42  # torque command (puck units, IPNM per N m at the motor)
    MT = 43  # max torque (same units)
    V = 44  # velocity command [counts/ms]
    MV = 45  # max velocity of trapezoidal moves [counts/ms]
    P = 48  # position [counts]
    E = 52  # trapezoidal move end point [counts]
    CTS = 68  # encoder counts per motor revolution
    HOLD = 77  # hold position (PID) after a move instead of going idle
    TSTOP = 78  # time without motion after which a move counts as stopped [ms]
    IPNM = 86  # puck current units per N m of motor torque


class SafetyProp(IntEnum):
    """Property ids of the safety module (``PL_Safety``, firmware ``VERS >= 61``)."""

    VERS = 0
    ROLE = 1
    STAT = 5
    MODE = 8  # SafetyModule::SafetyMode
    ZERO = 42  # 1 once the WAM's joint positions have been defined ("zeroed")
    IFAULT = 55  # number of coming velocity faults to ignore


class FtProp(IntEnum):
    """Property ids of the F/T sensor (``PL_ForceTorque``, one table for all versions)."""

    VERS = 0
    ROLE = 1
    STAT = 5
    MODE = 8
    FT = 54  # GET: force + torque replies; SET 0: tare
    A = 64  # GET: accelerometer reply (newer firmware only)


#: Lowest firmware versions whose property ids are the ones above.
MIN_MOTOR_FIRMWARE = 145
MIN_SAFETY_FIRMWARE = 61


class MotorMode(IntEnum):
    """Puck ``MODE`` values (motor_puck.h ``MotorMode``)."""

    IDLE = 0
    DUTY = 1
    TORQUE = 2
    PID = 3
    VELOCITY = 4
    TRAPEZOIDAL = 5


class PuckStatus(IntEnum):
    """Puck ``STAT`` values (puck.h, from the firmware's PARSE.H)."""

    RESET = 0  # in the monitor (boot loader): asleep
    ERR = 1
    READY = 2  # running the main firmware


#: ROLE & ROLE_MASK is the puck's role (puck.h).
ROLE_MASK = 0x1F
ROLE_TATER = 0
ROLE_GIMBALS = 1
ROLE_SAFETY = 2
ROLE_WRAPTOR = 3
ROLE_TRIGGER = 4
ROLE_BHAND = 5
ROLE_FORCE = 6
#: ROLE option bit: the hand puck has a fingertip strain gauge (puck.h ``RO_Strain``).
RO_STRAIN = 0x0800
#: Hand CMD values (hand.h ``CMD_HI``: home/initialize, ``CMD_CLOSE``, ``CMD_OPEN``).
HAND_CMD_HI = 13
HAND_CMD_CLOSE = 18
HAND_CMD_OPEN = 20


# ------------------------------------------------------------------ ids


def node_bus_id(to_id: int) -> int:
    """CAN id of a message from the host to node or group `to_id` (``nodeId2BusId``)."""
    return (to_id & TO_MASK) | (HOST_ID << NODE_ID_WIDTH)


def encode_bus_id(from_id: int, to_id: int) -> int:
    """CAN id of a message from node `from_id` to node or group `to_id` (``encodeBusId``)."""
    return (to_id & TO_MASK) | ((from_id & NODE_ID_MASK) << NODE_ID_WIDTH)


def decode_bus_id(bus_id: int) -> tuple[int, int]:
    """``(from_id, to_id)`` of a CAN id (``decodeBusId``)."""
    return (bus_id & FROM_MASK) >> NODE_ID_WIDTH, bus_id & TO_MASK


# ------------------------------------------------------------- payloads


def encode_get(prop: int) -> bytes:
    """Payload of a GET request: one byte, the property id."""
    return bytes([prop & PROPERTY_MASK])


def encode_set(prop: int, value: int) -> bytes:
    """Payload of a SET: property | SET_MASK, 0, then a 32-bit little-endian value."""
    v = int(value) & 0xFFFFFFFF  # two's complement, as the C code's int
    return bytes([(prop & PROPERTY_MASK) | SET_MASK, 0]) + v.to_bytes(4, "little")


def encode_property_reply(prop: int, value: int) -> bytes:
    """A puck's reply to a GET (the same layout as a SET); for fakes and tests."""
    return encode_set(prop, value)


def decode_property_reply(data: bytes, prop: int | None = None) -> tuple[int, int]:
    """``(property, value)`` of a reply to a GET (libbarrett ``StandardParser``).

    Raises:
        MessageError: the payload is not a 4- or 6-byte SET-style reply, or is
            for another property than `prop`.
    """
    if len(data) not in (4, 6):
        raise MessageError(f"puck reply: length {len(data)}, expected 4 or 6")
    if not data[0] & SET_MASK:
        raise MessageError("puck reply: first byte has no SET bit (a GET request, not a reply)")
    got = data[0] & PROPERTY_MASK
    if prop is not None and got != (prop & PROPERTY_MASK):
        raise MessageError(f"puck reply: property {got}, expected {prop & PROPERTY_MASK}")
    if data[1] != 0:
        raise MessageError(f"puck reply: second byte {data[1]}, expected 0")
    return got, int.from_bytes(data[2:], "little", signed=True)


def pack_torques(prop: int, torques: Sequence[int]) -> bytes:
    """Payload of a packed-torque message to a torque group (``sendPackedTorques``).

    After the property byte, 1-4 values as a big-endian stream of 14-bit two's
    complement numbers, left-aligned, saturated to +-``MAX_PUCK_TORQUE``:
    ``ATPPPPPP AAAAAAaa aaaaaaBB BBBBbbbb bbbbCCCC CCcccccc ccDDDDDD dddddddd``.
    (With 3 values libbarrett leaves the pad bits of byte 6 uninitialised; we send 0.)
    """
    n = len(torques)
    if not 1 <= n <= PUCKS_PER_TORQUE_GROUP:
        raise ValueError(f"pack_torques: {n} values, expected 1..{PUCKS_PER_TORQUE_GROUP}")
    stream = 0
    for t in torques:
        v = max(-MAX_PUCK_TORQUE, min(MAX_PUCK_TORQUE, int(t)))
        stream = (stream << 14) | (v & 0x3FFF)
    nbytes = (14 * n + 7) // 8
    stream <<= 8 * nbytes - 14 * n
    return bytes([(prop & PROPERTY_MASK) | SET_MASK]) + stream.to_bytes(nbytes, "big")


def unpack_torques(data: bytes, count: int) -> tuple[int, list[int]]:
    """``(property, torques)`` of a packed-torque payload of `count` values (for fakes, tests)."""
    nbytes = (14 * count + 7) // 8
    if len(data) != 1 + nbytes:
        raise MessageError(f"packed torques: length {len(data)}, expected {1 + nbytes} for {count}")
    stream = int.from_bytes(data[1:], "big") >> (8 * nbytes - 14 * count)
    out = []
    for i in reversed(range(count)):
        v = (stream >> (14 * i)) & 0x3FFF
        out.append(v - 0x4000 if v & 0x2000 else v)
    return data[0] & PROPERTY_MASK, out


def _twenty_two_bit(msb: int, mid: int, lsb: int) -> int:
    v = ((msb << 16) & 0x3F0000) | ((mid << 8) & 0xFF00) | (lsb & 0xFF)
    return v - 0x400000 if v & 0x200000 else v


def _twenty_two_bit_bytes(value: int) -> bytes:
    if not -0x200000 <= value < 0x200000:
        raise ValueError(f"position {value} does not fit 22 bits")
    v = value & 0x3FFFFF
    return bytes([(v >> 16) & 0x3F, (v >> 8) & 0xFF, v & 0xFF])


def decode_position(data: bytes) -> tuple[int, int | None]:
    """``(primary, secondary)`` encoder counts of a position reply (22-bit signed each).

    The secondary (a hand's breakaway encoder, or a joint encoder) is present
    only in a 6-byte reply (``CombinedPositionParser``).
    """
    if len(data) == 3:
        return _twenty_two_bit(data[0], data[1], data[2]), None
    if len(data) == 6:
        return (
            _twenty_two_bit(data[0], data[1], data[2]),
            _twenty_two_bit(data[3], data[4], data[5]),
        )
    raise MessageError(f"position reply: length {len(data)}, expected 3 or 6")


def encode_position(primary: int, secondary: int | None = None) -> bytes:
    """A position reply payload (for fakes and tests)."""
    out = _twenty_two_bit_bytes(primary)
    return out if secondary is None else out + _twenty_two_bit_bytes(secondary)


def int16_from_bytes(lsb: int, msb: int) -> int:
    """A signed 16-bit value sent least significant byte first (``twoByte2int``)."""
    v = ((msb & 0xFF) << 8) | (lsb & 0xFF)
    return v - 0x10000 if v & 0x8000 else v


def decode_triplet(data: bytes) -> tuple[tuple[int, int, int], int | None]:
    """Three int16 values of an F/T reply, and the optional trailing status byte.

    libbarrett reads exactly 6 bytes; a 7th byte, when the sensor sends one,
    flags saturated gauges (robot-facts.md) and is returned as is.
    """
    if len(data) not in (6, 7):
        raise MessageError(f"F/T reply: length {len(data)}, expected 6 (or 7 with status)")
    vals = (
        int16_from_bytes(data[0], data[1]),
        int16_from_bytes(data[2], data[3]),
        int16_from_bytes(data[4], data[5]),
    )
    return vals, (data[6] if len(data) == 7 else None)


def encode_triplet(values: Sequence[int], status: int | None = None) -> bytes:
    """An F/T reply payload (for fakes and tests)."""
    out = b"".join(int(v).to_bytes(2, "little", signed=True) for v in values)
    return out if status is None else out + bytes([status & 0xFF])
