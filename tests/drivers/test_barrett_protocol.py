"""libbarrett's CAN framing, without hardware (the bus itself: test_barrett_can_bus.py)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from grasp_hal.drivers.barrett import protocol as pr
from grasp_hal.hal.errors import MessageError

FAST = settings(max_examples=80, deadline=None)

# -------------------------------------------------------------------- ids


def test_bus_ids_follow_libbarrett() -> None:
    assert pr.node_bus_id(3) == 3  # host (0) to puck 3
    assert pr.node_bus_id(pr.Group.WAM) == 0x404
    assert pr.encode_bus_id(3, pr.Group.OTHER) == 0x466  # puck 3's property reply
    assert pr.encode_bus_id(11, pr.Group.MOTOR_POSITION) == (11 << 5) | 0x403
    assert pr.encode_bus_id(8, pr.Group.FT_FORCE) == (8 << 5) | 0x40A


@pytest.mark.parametrize("to_id", [*range(1, 32), *[int(g) for g in pr.Group]])
@pytest.mark.parametrize("from_id", [0, 1, 10, 14, 31])
def test_bus_id_round_trip(from_id: int, to_id: int) -> None:
    bus_id = pr.encode_bus_id(from_id, to_id)
    assert 0 <= bus_id <= 0x7FF
    assert pr.decode_bus_id(bus_id) == (from_id, to_id)


# --------------------------------------------------------------- payloads


def test_get_and_set_payloads() -> None:
    assert pr.encode_get(pr.MotorProp.P) == bytes([48])
    assert pr.encode_set(pr.MotorProp.MODE, 5) == bytes([8 | 0x80, 0, 5, 0, 0, 0])
    assert pr.encode_set(pr.MotorProp.T, -1) == bytes([42 | 0x80, 0, 0xFF, 0xFF, 0xFF, 0xFF])


@FAST
@given(st.integers(0, 127), st.integers(-(1 << 31), (1 << 31) - 1))
def test_property_reply_round_trip(prop: int, value: int) -> None:
    assert pr.decode_property_reply(pr.encode_property_reply(prop, value), prop) == (prop, value)


def test_four_byte_property_reply_is_sign_extended() -> None:
    assert pr.decode_property_reply(bytes([0x88, 0, 0xFE, 0xFF])) == (8, -2)


@pytest.mark.parametrize(
    ("data", "match"),
    [
        (bytes([8]), "length 1"),
        (bytes([8, 0, 1, 0, 0, 0]), "no SET bit"),
        (bytes([0x88, 1, 1, 0, 0, 0]), "second byte"),
        (bytes([0x89, 0, 1, 0, 0, 0]), "property 9, expected 8"),
    ],
)
def test_bad_property_replies_are_errors(data: bytes, match: str) -> None:
    with pytest.raises(MessageError, match=match):
        pr.decode_property_reply(data, 8)


def libbarrett_pack(prop: int, pt: list[int]) -> bytes:
    """motor_puck.cpp sendPackedTorques, transcribed case by case (with fall-through)."""
    sat = [math.floor(max(-8191, min(8191, v))) for v in pt]
    n = len(sat)
    data = [0] * 8
    tmp1 = tmp2 = 0
    if n >= 4:
        tmp1 = sat[3]
        data[7] = tmp1 & 0xFF
    if n >= 3:
        tmp2 = sat[2]
        data[6] = ((tmp2 << 6) & 0xC0) | ((tmp1 >> 8) & 0x3F)
        data[5] = (tmp2 >> 2) & 0xFF
    if n >= 2:
        tmp1 = sat[1]
        data[4] = ((tmp1 << 4) & 0xF0) | ((tmp2 >> 10) & 0x0F)
        data[3] = (tmp1 >> 4) & 0xFF
    tmp2 = sat[0]
    data[2] = ((tmp2 << 2) & 0xFC) | ((tmp1 >> 12) & 0x03)
    data[1] = (tmp2 >> 6) & 0xFF
    data[0] = prop | 0x80
    return bytes(data[: 8 if n == 4 else 1 + 2 * n])


@FAST
@given(st.lists(st.integers(-9000, 9000), min_size=1, max_size=4))
def test_packed_torques_match_libbarrett_bit_for_bit(pt: list[int]) -> None:
    packed = pr.pack_torques(pr.MotorProp.T, pt)
    assert packed == libbarrett_pack(42, pt)
    _, back = pr.unpack_torques(packed, len(pt))
    assert back == [max(-8191, min(8191, v)) for v in pt]


def test_packed_torque_lengths() -> None:
    assert [len(pr.pack_torques(42, [0] * n)) for n in (1, 2, 3, 4)] == [3, 5, 7, 8]
    with pytest.raises(ValueError, match="1..4"):
        pr.pack_torques(42, [0] * 5)


@FAST
@given(st.integers(-(1 << 21), (1 << 21) - 1), st.none() | st.integers(-(1 << 21), (1 << 21) - 1))
def test_position_reply_round_trip(primary: int, secondary: int | None) -> None:
    assert pr.decode_position(pr.encode_position(primary, secondary)) == (primary, secondary)


def test_position_reply_is_22_bit_sign_extended() -> None:
    assert pr.decode_position(bytes([0x3F, 0xFF, 0xFF])) == (-1, None)
    assert pr.decode_position(bytes([0x20, 0x00, 0x00])) == (-(1 << 21), None)
    assert pr.decode_position(bytes([0xC1, 0x00, 0x00])) == (1 << 16, None)  # top 2 bits ignored
    with pytest.raises(MessageError, match="length 4"):
        pr.decode_position(bytes(4))


def test_ft_reply_with_status_byte() -> None:
    raw, status = pr.decode_triplet(pr.encode_triplet((1, -2, 3), status=0x04))
    assert raw == (1, -2, 3) and status == 4
    with pytest.raises(MessageError, match="length 5"):
        pr.decode_triplet(bytes(5))
