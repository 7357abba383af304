"""Raw puck units <-> SI. Pure functions; the only place raw units are scaled.

Sources (BarrettTechnology/libbarrett unless said otherwise):

- WAM transmission: ``config/wam7w.conf`` ``low_level.j2mp`` (joint -> motor
  angle); ``include/barrett/products/detail/low_level_wam-inl.h`` derives
  ``m2jp = inverse(j2mp)``, ``j2mt = m2jp^T`` (joint -> motor torque),
  ``p2jp = m2jp * diag(rad/count)``, ``j2pp = diag(count/rad) * j2mp``,
  ``j2pt = diag(IPNM) * j2mt``.
- Counts per revolution and IPNM: read from each puck (``MotorPuck::update``:
  ``CTS``, ``IPNM``, ``rpc = 2 pi / CTS``); 4096 counts/rev on the WAM and the
  BH8-280 (also hard-coded in Bielefeld's RSB BH8 interface: ``cts = 4096``).
  ``Puck::DEFAULT_IPNM = 2700`` (puck.h) is only a fallback for tests.
- BH8-280: ``include/barrett/products/hand.h`` ``J2_RATIO = 125``,
  ``J2_ENCODER_RATIO = 50``, ``J3_RATIO = 375``, ``SPREAD_RATIO = 17.5``;
  ``src/products/hand.cpp`` (``j2pp``, ``j2pt``, ``update``, velocity in counts/ms).
- F/T: ``include/barrett/products/force_torque_sensor.h`` scale factors 256
  (force), 4096 (torque), 1024 (accel; an earlier revision used 16).
- Strain: 12-bit counts, passed through (hal.strain).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from grasp_hal.drivers.barrett.protocol import MAX_PUCK_TORQUE
from grasp_hal.hal.errors import LimitError, MessageError
from grasp_hal.hal.strain import RAW_MAX, RAW_MIN, StrainReading

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

TWO_PI = 2.0 * math.pi

# ------------------------------------------------------------ motor pucks

#: Encoder counts per motor revolution of the WAM and BH8-280 pucks (property CTS).
COUNTS_PER_REV = 4096
#: libbarrett's default puck current units per N m (puck.h ``DEFAULT_IPNM``).
DEFAULT_IPNM = 2700


def counts_per_rad(cts: ArrayLike = COUNTS_PER_REV) -> FloatArray:
    """Encoder counts per motor radian [counts/rad] (``MotorPuck::getCountsPerRad``)."""
    return np.asarray(cts, dtype=np.float64) / TWO_PI


# ------------------------------------------------------- WAM transmission

#: Joint angle -> motor angle of the 7-DOF WAM (wam7w.conf ``j2mp``): J1 and J4
#: single cable drives (-42, -18), J2/J3 the shoulder differential (28.25,
#: 16.8155), J5/J6 the wrist differential (9.7; JHU sawBarrett's osaWAM.cpp has
#: 9.48 for an older wrist), J7 -14.93.
WAM7_J2MP: FloatArray = np.array(
    [
        [-42.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [0.0, 28.25, -16.8155, 0.0, 0.0, 0.0, 0.0],
        [0.0, -28.25, -16.8155, 0.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, -18.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, 0.0, 9.7, -9.7, 0.0],
        [0.0, 0.0, 0.0, 0.0, 9.7, 9.7, 0.0],
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -14.93],
    ]
)
#: Motor angle -> joint angle (low_level_wam-inl.h: ``m2jp = inverse(j2mp)``).
WAM7_M2JP: FloatArray = np.linalg.inv(WAM7_J2MP).astype(np.float64)
#: Joint torque -> motor torque (``j2mt = m2jp^T``: the same power on both sides).
WAM7_J2MT: FloatArray = WAM7_M2JP.T.copy()
for _m in (WAM7_J2MP, WAM7_M2JP, WAM7_J2MT):
    _m.setflags(write=False)


def _vec7(name: str, value: ArrayLike) -> FloatArray:
    arr = np.asarray(value, dtype=np.float64).reshape(-1)
    if arr.shape != (7,):
        raise ValueError(f"{name}: expected 7 values, got {arr.shape[0]}")
    return arr


def motor_counts_to_joint_positions(
    counts: ArrayLike, cts: ArrayLike = COUNTS_PER_REV
) -> FloatArray:
    """Joint angles [rad] from the seven arm pucks' encoder counts (``p2jp``).

    Args:
        counts: puck positions P of pucks 1-7 [counts].
        cts: counts per motor revolution, one per puck or one for all.
    """
    motor_rad = _vec7("arm counts", counts) / counts_per_rad(cts)
    return WAM7_M2JP @ motor_rad


def joint_positions_to_motor_counts(q: ArrayLike, cts: ArrayLike = COUNTS_PER_REV) -> FloatArray:
    """Puck positions [counts, unrounded] of joint angles `q` [rad] (``j2pp``)."""
    return counts_per_rad(cts) * (WAM7_J2MP @ _vec7("arm q", q))


def joint_torques_to_puck_torques(tau: ArrayLike, ipnm: ArrayLike = DEFAULT_IPNM) -> FloatArray:
    """Puck torque commands [puck units, unrounded, unsaturated] of joint torques [N m].

    ``j2pt = diag(IPNM) * j2mt``: motor torques [N m] scaled by each puck's IPNM.
    """
    return np.asarray(ipnm, dtype=np.float64) * (WAM7_J2MT @ _vec7("arm tau", tau))


def puck_torques_to_joint_torques(pt: ArrayLike, ipnm: ArrayLike = DEFAULT_IPNM) -> FloatArray:
    """Joint torques [N m] that puck torques `pt` [puck units] produce (inverse of j2pt).

    ``j2mt^-1 = (m2jp^T)^-1 = j2mp^T``.
    """
    motor_nm = _vec7("arm puck torques", pt) / np.asarray(ipnm, dtype=np.float64)
    return WAM7_J2MP.T @ motor_nm


#: Joints coupled by a transmission (read off WAM7_J2MP): the shoulder
#: differential J2/J3 and the wrist differential J5/J6; the rest are single drives.
WAM7_TRANSMISSION_BLOCKS: tuple[tuple[int, ...], ...] = ((0,), (1, 2), (3,), (4, 5), (6,))


def limit_puck_torques(pt: ArrayLike) -> FloatArray:
    """Puck torques within +-MAX_PUCK_TORQUE, scaling coupled pucks together.

    Clipping one puck of a differential alone would change the torque of the
    other joint of the pair, possibly beyond its limit; scaling both pucks of
    the pair by the same factor scales both joint torques by it instead, so
    nothing ever exceeds what was asked. (libbarrett saturates each puck alone.)
    """
    out = np.array(pt, dtype=np.float64).reshape(-1)
    if out.shape != (7,):
        raise ValueError(f"arm puck torques: expected 7 values, got {out.shape[0]}")
    for block in WAM7_TRANSMISSION_BLOCKS:
        idx = list(block)
        peak = float(np.max(np.abs(out[idx])))
        if peak > MAX_PUCK_TORQUE:
            out[idx] *= MAX_PUCK_TORQUE / peak
    return out


def saturate_puck_torques(pt: ArrayLike) -> IntArray:
    """Integer puck torques as sent: floor of the value saturated to +-MAX_PUCK_TORQUE.

    The same as ``MotorPuck::sendPackedTorques``' ``floor(saturate(x, 8191))``.
    """
    arr = np.clip(np.asarray(pt, dtype=np.float64), -MAX_PUCK_TORQUE, MAX_PUCK_TORQUE)
    return np.floor(arr).astype(np.int64)


# ------------------------------------------------------------- BH8-280

#: Motor turns per inner-link turn (hand.h ``J2_RATIO``).
BH8_J2_RATIO = 125.0
#: Breakaway (secondary) encoder turns per inner-link turn (``J2_ENCODER_RATIO``).
BH8_J2_ENCODER_RATIO = 50.0
#: Motor turns per distal-link turn before breakaway (``J3_RATIO``): the distal
#: link turns at 125/375 = 1/3 of the inner link.
BH8_J3_RATIO = 375.0
#: Motor turns per spread turn (``SPREAD_RATIO``).
BH8_SPREAD_RATIO = 17.5
#: Motor order of the hand pucks 11-14.
HAND_RATIOS = (BH8_J2_RATIO, BH8_J2_RATIO, BH8_J2_RATIO, BH8_SPREAD_RATIO)


def _hand_ratio(motor: int) -> float:
    if not 0 <= motor < 4:
        raise ValueError(f"hand motor index {motor} outside 0..3 (F1, F2, F3, SPREAD)")
    return HAND_RATIOS[motor]


def finger_angles_from_counts(
    primary: int, secondary: int | None = None, cts: float = COUNTS_PER_REV
) -> tuple[float, float]:
    """Inner-link and distal (relative to the inner link) angles [rad] of a finger.

    With the breakaway encoder (`secondary`), both links are measured even after
    the TorqueSwitch breaks away; without it the distal angle is inferred from
    the coupling, valid only before breakaway (hand.cpp ``Hand::update``).

    Args:
        primary: motor encoder [counts].
        secondary: breakaway encoder [counts], or None when the puck has none.
        cts: motor counts per revolution.
    """
    motor_rad = primary * TWO_PI / cts
    if secondary is None:
        inner = motor_rad / BH8_J2_RATIO
        return inner, inner * BH8_J2_RATIO / BH8_J3_RATIO
    inner = secondary * TWO_PI / cts / BH8_J2_ENCODER_RATIO
    return inner, motor_rad * (1.0 / BH8_J2_RATIO + 1.0 / BH8_J3_RATIO) - inner


def spread_angle_from_counts(primary: int, cts: float = COUNTS_PER_REV) -> float:
    """Spread angle [rad] from the spread puck's motor encoder [counts]."""
    return primary * TWO_PI / cts / BH8_SPREAD_RATIO


def hand_angle_to_counts(angle: float, motor: int, cts: float = COUNTS_PER_REV) -> float:
    """Motor counts [unrounded] of an inner-link (fingers) or spread angle [rad]."""
    return angle * cts / TWO_PI * _hand_ratio(motor)


def hand_velocity_to_puck(velocity: float, motor: int, cts: float = COUNTS_PER_REV) -> float:
    """Puck V/MV [counts/ms, unrounded] of an inner-link or spread speed [rad/s].

    libbarrett ``Hand::velocityMove`` divides counts/s by 1000.
    """
    return velocity * cts / TWO_PI * _hand_ratio(motor) / 1000.0


def hand_torque_to_puck(torque: float, motor: int, ipnm: float = DEFAULT_IPNM) -> float:
    """Puck T/MT [puck units, unrounded] of an inner-joint or spread torque [N m].

    hand.cpp: ``j2pt = IPNM / ratio``.
    """
    return torque * ipnm / _hand_ratio(motor)


def hand_puck_to_torque(puck_torque: float, motor: int, ipnm: float = DEFAULT_IPNM) -> float:
    """Inner-joint or spread torque [N m] of a puck torque [puck units]."""
    return puck_torque * _hand_ratio(motor) / ipnm


# ------------------------------------------------------- wrist F/T sensor

#: Raw counts per N (ForceParser::SCALE_FACTOR).
FT_FORCE_COUNTS_PER_N = 256.0
#: Raw counts per N m (TorqueParser::SCALE_FACTOR).
FT_TORQUE_COUNTS_PER_NM = 4096.0
#: Raw counts per m/s^2 (AccelParser::SCALE_FACTOR, newer libbarrett).
FT_ACCEL_COUNTS_PER_MPS2 = 1024.0
INT16_MIN = -(1 << 15)
INT16_MAX = (1 << 15) - 1


def _raw_triplet(name: str, raw: Sequence[int]) -> FloatArray:
    if len(raw) != 3:
        raise MessageError(f"{name}: expected 3 raw values, got {len(raw)}")
    for v in raw:
        if isinstance(v, bool) or int(v) != v or not INT16_MIN <= v <= INT16_MAX:
            raise MessageError(f"{name}: raw value {v!r} is not a signed 16-bit integer")
    return np.array([float(v) for v in raw])


def _to_raw(name: str, value: ArrayLike, scale: float) -> tuple[int, int, int]:
    arr = np.asarray(value, dtype=np.float64).reshape(-1)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: expected 3 finite values, got {arr.tolist()}")
    raw = np.rint(arr * scale)
    if np.any(raw < INT16_MIN) or np.any(raw > INT16_MAX):
        lo, hi = INT16_MIN / scale, INT16_MAX / scale
        raise LimitError(f"{name}: {arr.tolist()} outside the sensor's {lo:g}..{hi:g}")
    a, b, c = (int(x) for x in raw)
    return a, b, c


def ft_force_from_raw(raw: Sequence[int]) -> FloatArray:
    """Force [N] of the three raw int16 force values."""
    return _raw_triplet("ft.force", raw) / FT_FORCE_COUNTS_PER_N


def ft_torque_from_raw(raw: Sequence[int]) -> FloatArray:
    """Torque [N m] of the three raw int16 torque values."""
    return _raw_triplet("ft.torque", raw) / FT_TORQUE_COUNTS_PER_NM


def ft_accel_from_raw(raw: Sequence[int]) -> FloatArray:
    """Acceleration [m/s^2] of the three raw int16 accelerometer values."""
    return _raw_triplet("ft.accel", raw) / FT_ACCEL_COUNTS_PER_MPS2


def ft_force_to_raw(force: ArrayLike) -> tuple[int, int, int]:
    """Raw int16 values of a force [N] (for fakes and tests).

    Raises:
        LimitError: outside what 16 bits hold (about +-128 N).
    """
    return _to_raw("ft.force", force, FT_FORCE_COUNTS_PER_N)


def ft_torque_to_raw(torque: ArrayLike) -> tuple[int, int, int]:
    """Raw int16 values of a torque [N m] (about +-8 N m representable)."""
    return _to_raw("ft.torque", torque, FT_TORQUE_COUNTS_PER_NM)


def ft_accel_to_raw(accel: ArrayLike) -> tuple[int, int, int]:
    """Raw int16 values of an acceleration [m/s^2] (about +-32 m/s^2)."""
    return _to_raw("ft.accel", accel, FT_ACCEL_COUNTS_PER_MPS2)


# ------------------------------------------------------ fingertip strain


def strain_from_raw(raw: int, finger: str) -> int:
    """A fingertip strain value [counts], checked: raw 12-bit, passed through unscaled.

    Raises:
        MessageError: not an integer in 0..4095; the message names the finger.
    """
    if isinstance(raw, bool) or not isinstance(raw, (int, np.integer)):
        raise MessageError(f"hand.strain.{finger}: {raw!r} is not an integer count")
    if not RAW_MIN <= raw <= RAW_MAX:
        raise MessageError(f"hand.strain.{finger}: {raw} outside {RAW_MIN}..{RAW_MAX}")
    return int(raw)


def strain_reading_from_raw(raw: Sequence[int]) -> StrainReading:
    """The StrainReading of F1, F2, F3's raw SG values."""
    if len(raw) != 3:
        raise MessageError(f"hand.strain: expected 3 values, got {len(raw)}")
    a, b, c = (strain_from_raw(v, f) for v, f in zip(raw, ("F1", "F2", "F3"), strict=True))
    return StrainReading((a, b, c))
