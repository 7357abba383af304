"""Raw puck units <-> SI: F/T scaling, strain validation, the WAM and BH8-280 transmissions.

The transmission tests check the driver's matrices against independent
formulas written from the drive ratios (and against the numbers JHU's
sawBarrett hard-codes), not against the driver's own inverse.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from grasp_hal.drivers.barrett import conversions as cv
from grasp_hal.drivers.barrett import protocol as pr
from grasp_hal.hal.arm import WAM7_LIMITS
from grasp_hal.hal.errors import LimitError, MessageError

int16 = st.integers(min_value=-(1 << 15), max_value=(1 << 15) - 1)
triplet = st.tuples(int16, int16, int16)
FAST = settings(max_examples=60, deadline=None)

# ------------------------------------------------------------------ F/T


def test_ft_scale_256_counts_per_newton_4096_per_newton_metre() -> None:
    assert cv.ft_force_from_raw([256, -256, 0]).tolist() == [1.0, -1.0, 0.0]
    assert cv.ft_torque_from_raw([4096, -4096, 2048]).tolist() == [1.0, -1.0, 0.5]
    assert cv.ft_accel_from_raw([1024, -512, 0]).tolist() == [1.0, -0.5, 0.0]


def test_ft_representable_range_is_int16() -> None:
    assert cv.ft_force_from_raw([32767, -32768, 0]).tolist() == pytest.approx(
        [32767 / 256, -128.0, 0.0]
    )
    assert cv.ft_torque_from_raw([-32768, 0, 0])[0] == -8.0


def test_int16_sign_handling_on_the_wire() -> None:
    assert pr.int16_from_bytes(0xFF, 0xFF) == -1
    assert pr.int16_from_bytes(0x00, 0x80) == -32768
    assert pr.int16_from_bytes(0xFF, 0x7F) == 32767
    assert pr.int16_from_bytes(0x00, 0x01) == 256  # lsb first: 1 N
    raw, status = pr.decode_triplet(bytes([0x00, 0xFF, 0x00, 0x01, 0xFF, 0xFF]))
    assert raw == (-256, 256, -1) and status is None
    assert cv.ft_force_from_raw(raw).tolist() == [-1.0, 1.0, -1 / 256]


@FAST
@given(triplet)
def test_ft_raw_si_raw_round_trip(raw: tuple[int, int, int]) -> None:
    assert cv.ft_force_to_raw(cv.ft_force_from_raw(raw)) == raw
    assert cv.ft_torque_to_raw(cv.ft_torque_from_raw(raw)) == raw
    assert cv.ft_accel_to_raw(cv.ft_accel_from_raw(raw)) == raw
    wire = pr.encode_triplet(raw)
    assert pr.decode_triplet(wire) == (raw, None)


@FAST
@given(st.tuples(*[st.floats(-127.0, 127.0)] * 3))
def test_ft_si_raw_si_within_half_a_count(force: tuple[float, float, float]) -> None:
    back = cv.ft_force_from_raw(cv.ft_force_to_raw(force))
    assert np.all(np.abs(back - np.array(force)) <= 0.5 / 256 + 1e-12)


def test_ft_out_of_range_and_bad_raw_values_are_errors() -> None:
    with pytest.raises(LimitError, match="ft.force"):
        cv.ft_force_to_raw([200.0, 0.0, 0.0])
    with pytest.raises(LimitError, match="ft.torque"):
        cv.ft_torque_to_raw([0.0, -9.0, 0.0])
    for bad in ([40000, 0, 0], [1.5, 0, 0], [True, 0, 0]):
        with pytest.raises(MessageError, match="ft.force"):
            cv.ft_force_from_raw(bad)  # type: ignore[arg-type]
    with pytest.raises(MessageError, match="3 raw values"):
        cv.ft_torque_from_raw([1, 2])


# --------------------------------------------------------------- strain


@pytest.mark.parametrize("raw", [0, 1, 2048, 4095])
def test_strain_counts_pass_through(raw: int) -> None:
    assert cv.strain_from_raw(raw, "F2") == raw
    assert cv.strain_reading_from_raw([raw, 2048, raw]).raw == (raw, 2048, raw)


@pytest.mark.parametrize("raw", [-1, 4096, 70000, 2048.0, True, None])
def test_strain_out_of_range_or_not_a_count_is_an_error_naming_the_finger(raw: object) -> None:
    with pytest.raises(MessageError, match=r"hand\.strain\.F3"):
        cv.strain_from_raw(raw, "F3")  # type: ignore[arg-type]
    with pytest.raises(MessageError, match=r"hand\.strain\.F1"):
        cv.strain_reading_from_raw([raw, 2048, 2048])  # type: ignore[list-item]


# ------------------------------------------------------- WAM transmission

RAD_PER_COUNT = 2 * math.pi / 4096


def independent_joint_angles(counts: np.ndarray) -> np.ndarray:
    """Joint angles from motor counts, written directly from the drive ratios.

    wam7w.conf: m1 = -42 q1; m2 = 28.25 q2 - 16.8155 q3; m3 = -28.25 q2 - 16.8155 q3;
    m4 = -18 q4; m5 = 9.7 (q5 - q6); m6 = 9.7 (q5 + q6); m7 = -14.93 q7.
    """
    m = counts * RAD_PER_COUNT
    return np.array(
        [
            -m[0] / 42.0,
            (m[1] - m[2]) / (2 * 28.25),
            -(m[1] + m[2]) / (2 * 16.8155),
            -m[3] / 18.0,
            (m[4] + m[5]) / (2 * 9.7),
            (m[5] - m[4]) / (2 * 9.7),
            -m[6] / 14.93,
        ]
    )


counts7 = st.lists(st.integers(-200_000, 200_000), min_size=7, max_size=7)


@FAST
@given(counts7)
def test_encoder_counts_to_joint_angles_match_the_drive_ratios(counts: list[int]) -> None:
    c = np.array(counts, dtype=float)
    np.testing.assert_allclose(
        cv.motor_counts_to_joint_positions(c), independent_joint_angles(c), rtol=1e-12, atol=1e-12
    )


def test_m2jp_matches_sawbarretts_hardcoded_shoulder_numbers() -> None:
    # jhu-saw/sawBarrett code/osaWAM.cpp, mpos2jpos for J1..J4 (its wrist is an older 9.48).
    m2jp = cv.WAM7_M2JP
    assert m2jp[0, 0] == pytest.approx(-0.0238095, abs=1e-7)
    assert m2jp[1, 1] == pytest.approx(0.0176991, abs=1e-7)
    assert m2jp[1, 2] == pytest.approx(-0.0176991, abs=1e-7)
    assert m2jp[2, 1] == pytest.approx(-0.0297345, abs=1e-7)
    assert m2jp[2, 2] == pytest.approx(-0.0297345, abs=1e-7)
    assert m2jp[3, 3] == pytest.approx(-0.0555556, abs=1e-7)
    assert m2jp[6, 6] == pytest.approx(-0.0669792, abs=1e-7)


def test_one_motor_revolution_of_j1_is_one_42nd_turn_backwards() -> None:
    q = cv.motor_counts_to_joint_positions([4096, 0, 0, 0, 0, 0, 0])
    np.testing.assert_allclose(q, [-2 * math.pi / 42, 0, 0, 0, 0, 0, 0], atol=1e-15)


def test_counts_per_revolution_is_per_puck() -> None:
    cts = [4096, 4096, 4096, 4096, 8192, 8192, 4096]
    q = cv.motor_counts_to_joint_positions([0, 0, 0, 0, 8192, 8192, 0], cts)
    # 8192 counts at 8192 counts/rev: one revolution of motors 5 and 6 -> J5 only.
    np.testing.assert_allclose(q, [0, 0, 0, 0, 2 * math.pi / 9.7, 0, 0], atol=1e-12)


joint_q = st.tuples(
    *[
        st.floats(float(lo), float(hi))
        for lo, hi in zip(WAM7_LIMITS.lower, WAM7_LIMITS.upper, strict=True)
    ]
)


@FAST
@given(joint_q)
def test_joint_motor_joint_round_trip_is_identity(q: tuple[float, ...]) -> None:
    counts = cv.joint_positions_to_motor_counts(q)
    np.testing.assert_allclose(cv.motor_counts_to_joint_positions(counts), q, atol=1e-12)


@FAST
@given(counts7)
def test_motor_joint_motor_round_trip_is_identity(counts: list[int]) -> None:
    q = cv.motor_counts_to_joint_positions(counts)
    np.testing.assert_allclose(cv.joint_positions_to_motor_counts(q), counts, atol=1e-6)


torques7 = st.tuples(*[st.floats(-50.0, 50.0)] * 7)


@FAST
@given(torques7, st.tuples(*[st.floats(-2.0, 2.0)] * 7))
def test_torque_map_conserves_power(tau: tuple[float, ...], dq: tuple[float, ...]) -> None:
    # tau_joint . dq_joint == tau_motor . dq_motor: what j2mt = m2jp^T guarantees.
    tm = cv.WAM7_J2MT @ np.array(tau)
    dm = cv.WAM7_J2MP @ np.array(dq)
    assert float(np.dot(tau, dq)) == pytest.approx(float(np.dot(tm, dm)), abs=1e-9)


def test_joint_torque_to_puck_torque_scales_by_ipnm_and_the_ratios() -> None:
    pt = cv.joint_torques_to_puck_torques([42.0, 0, 0, 18.0, 0, 0, 14.93], ipnm=2700)
    # J1, J4, J7 are single drives: 1 N m at the motor per ratio N m at the joint.
    np.testing.assert_allclose(pt, [-2700, 0, 0, -2700, 0, 0, -2700], atol=1e-9)
    # J2 alone drives motors 2 and 3 in opposite directions, half each.
    pt = cv.joint_torques_to_puck_torques([0, 56.5, 0, 0, 0, 0, 0], ipnm=1000)
    np.testing.assert_allclose(pt, [0, 1000, -1000, 0, 0, 0, 0], atol=1e-9)


@FAST
@given(torques7, st.lists(st.integers(1000, 5000), min_size=7, max_size=7))
def test_puck_torques_back_to_joint_torques(tau: tuple[float, ...], ipnm: list[int]) -> None:
    pt = cv.joint_torques_to_puck_torques(tau, ipnm)
    np.testing.assert_allclose(cv.puck_torques_to_joint_torques(pt, ipnm), tau, atol=1e-9)


def test_saturation_floors_and_clips_like_libbarrett() -> None:
    out = cv.saturate_puck_torques([1.7, -1.2, 9000.0, -9000.0, 8191.0, -8191.0, 0.0])
    assert out.tolist() == [1, -2, 8191, -8191, 8191, -8191, 0]


def test_limit_scales_a_differential_pair_together() -> None:
    pt = np.array([0.0, 16382.0, 4000.0, 0.0, 0.0, 0.0, 9000.0])
    out = cv.limit_puck_torques(pt)
    np.testing.assert_allclose(out, [0, 8191, 2000, 0, 0, 0, 8191])
    # scaling the pair scales both joint torques by the same factor
    t_in = cv.puck_torques_to_joint_torques(pt, 2700)
    t_out = cv.puck_torques_to_joint_torques(out, 2700)
    np.testing.assert_allclose(t_out[1:3], 0.5 * t_in[1:3])


# -------------------------------------------------------------- BH8-280


def test_finger_counts_to_inner_link_angle() -> None:
    counts_per_inner_rad = 4096 / (2 * math.pi) * 125
    inner, outer = cv.finger_angles_from_counts(round(counts_per_inner_rad * 1.0))
    assert inner == pytest.approx(1.0, abs=1e-5)
    assert outer == pytest.approx(inner / 3)  # 125:375 coupling before breakaway
    # the inner link's 140 degrees is about 199,000 counts
    assert cv.hand_angle_to_counts(math.radians(140), 0) == pytest.approx(199_111, abs=1)


def test_breakaway_encoder_tracks_the_links_separately() -> None:
    inner = 0.9
    primary = round(inner * 4096 / (2 * math.pi) * 125)
    secondary = round(inner * 4096 / (2 * math.pi) * 50)
    a, b = cv.finger_angles_from_counts(primary, secondary)
    assert a == pytest.approx(inner, abs=1e-4) and b == pytest.approx(inner / 3, abs=1e-4)
    # after breakaway: the inner link is blocked, the motor turns on, the distal
    # link alone moves at 1/93.75 of the motor (= 1/125 + 1/375)
    extra = 4096 * 3  # three motor turns
    a2, b2 = cv.finger_angles_from_counts(primary + extra, secondary)
    assert a2 == pytest.approx(a)
    assert b2 - b == pytest.approx(3 * 2 * math.pi / 93.75)


def test_spread_velocity_and_torque_units() -> None:
    assert cv.spread_angle_from_counts(round(4096 * 17.5 / 2)) == pytest.approx(math.pi)
    # 1 rad/s of the inner link: 125 motor rad/s = 81,487 counts/s = 81.5 counts/ms
    assert cv.hand_velocity_to_puck(1.0, 1) == pytest.approx(4096 * 125 / (2 * math.pi) / 1000)
    assert cv.hand_torque_to_puck(1.25, 2, ipnm=2000) == pytest.approx(20.0)
    assert cv.hand_puck_to_torque(20.0, 2, ipnm=2000) == pytest.approx(1.25)
    assert cv.hand_torque_to_puck(1.75, 3, ipnm=2000) == pytest.approx(200.0)
    with pytest.raises(ValueError, match="hand motor index"):
        cv.hand_torque_to_puck(1.0, 4)
