"""The driver node's last line of defence, as pure functions over HAL values.

Whatever the controller sends: torques are clamped to the arm's limits and
never non-finite; a joint too fast or beyond its range, or a wrist force above
the limit, asks for HOLD; a finger whose strain gauge leaves the safe range
stops closing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from grasp_hal.hal.arm import WAM7_LIMITS, JointLimits
from grasp_hal.hal.driver import RobotState
from grasp_hal.hal.hand import FINGERS, HandCommand, HandMode, HandState
from grasp_hal.hal.strain import RAW_SAFE_RANGE, StrainReading
from grasp_hal.runtime.settings import check_settings, setting

#: The joint velocity feedback gain a command may ask for at most [N m s/rad]: K dt / I stays
#: well under 2 for the lightest wrist inertia.
MAX_DAMPING = np.array([100.0, 100.0, 50.0, 50.0, 10.0, 10.0, 2.5])
#: The joint stiffness a joint reference may ask for at most [N m/rad]: three times the
#: controller's hold gains, K dt^2 / I well under 1 for the lightest wrist inertia.
MAX_STIFFNESS = np.array([900.0, 1800.0, 600.0, 450.0, 60.0, 60.0, 12.0])


@dataclass(frozen=True)
class SafetyLimits:
    """What the driver node enforces (a stack's ``driver.limits``).

    Attributes:
        joints: joint position, velocity and torque limits (the arm's, or tighter).
        strain_range: raw strain counts [lo, hi] outside which a finger stops closing.
        The other fields' docs and ranges are in their `setting`.
    """

    joints: JointLimits = field(default_factory=lambda: WAM7_LIMITS)
    position_tolerance: float = setting(0.05, 0.0, 1.0, "radians", "how far beyond a joint limit the arm may be "
                                        "before HOLD; inside it, only moving further out trips")
    outward_speed: float = setting(0.05, 0.0, 2.5, "rad/s",
                                   "speed away from the range that trips inside the tolerance")
    force_limit: float = setting(80.0, 1.0, 10_000.0, "newtons", "largest wrist force magnitude")
    strain_range: tuple[int, int] = RAW_SAFE_RANGE
    max_damping: np.ndarray = setting(MAX_DAMPING, 0.0, MAX_DAMPING, "gains [N m s/rad]",
                                      "largest joint velocity feedback gain a command may ask the driver to "
                                      "refresh every tick; larger gains are clamped", size=7)
    max_stiffness: np.ndarray = setting(MAX_STIFFNESS, 0.0, MAX_STIFFNESS, "gains [N m/rad]",
                                        "largest joint stiffness a joint reference may ask the driver's servo "
                                        "for; larger gains are clamped", size=7)

    def __post_init__(self) -> None:
        j, arm = self.joints, WAM7_LIMITS
        if not isinstance(j, JointLimits):
            raise ValueError(f"joints: expected joint limits, got {j!r}")
        if (np.any(j.lower < arm.lower) or np.any(j.upper > arm.upper) or np.any(j.velocity > arm.velocity)
                or np.any(j.torque > arm.torque)):
            raise ValueError("joints: expected the WAM's limits or tighter (lower >= "
                             f"{arm.lower.tolist()}, upper <= {arm.upper.tolist()}, velocity <= "
                             f"{arm.velocity.tolist()}, torque <= {arm.torque.tolist()})")
        check_settings(self)
        sr = self.strain_range
        if (not isinstance(sr, (tuple, list)) or len(sr) != 2 or not all(type(x) is int for x in sr)
                or not 0 <= sr[0] < sr[1] <= 4095):
            raise ValueError(f"strain_range: expected whole counts [lo, hi] with 0 <= lo < hi <= 4095, got {sr!r}")
        object.__setattr__(self, "strain_range", tuple(sr))

    def as_dict(self) -> dict[str, Any]:
        """The limits as plain values (JSON), every field by its name."""
        j = self.joints
        return {
            "joints": {k: getattr(j, k).tolist() for k in ("lower", "upper", "velocity", "torque")},
            "position_tolerance": self.position_tolerance,
            "outward_speed": self.outward_speed,
            "force_limit": self.force_limit,
            "strain_range": list(self.strain_range),
            "max_damping": self.max_damping.tolist(),
            "max_stiffness": self.max_stiffness.tolist(),
        }


_LISTS: dict[int, tuple[JointLimits, np.ndarray, list[float], list[float], list[float]]] = {}


def _limit_lists(j: JointLimits) -> tuple[JointLimits, np.ndarray, list[float], list[float], list[float]]:
    """(j, -torque, velocity, lower, upper) of a JointLimits (frozen: computed once each)."""
    got = _LISTS.get(id(j))
    if got is None or got[0] is not j:
        got = (j, -j.torque, j.velocity.tolist(), j.lower.tolist(), j.upper.tolist())
        if len(_LISTS) > 64:
            _LISTS.clear()
        _LISTS[id(j)] = got
    return got


def clamp_torque(tau: np.ndarray, limits: SafetyLimits) -> tuple[np.ndarray | None, bool]:
    """(clamped torque, read-only, and whether clamping changed it); None when any
    value is not finite."""
    tau = np.asarray(tau, dtype=float)
    lim = limits.joints.torque
    if tau.shape != lim.shape:
        return None, False
    values = tau.tolist()
    if not all(map(math.isfinite, values)):
        return None, False
    # np.clip's result for finite values, by two cheaper ufuncs
    out = np.minimum(np.maximum(tau, _limit_lists(limits.joints)[1]), lim)
    out.setflags(write=False)
    return out, out.tolist() != values


def arm_violation(state: RobotState, limits: SafetyLimits) -> str | None:
    """Why the arm must HOLD now (too fast, or beyond a joint limit), or None."""
    j = limits.joints
    q, dq = state.arm.q, state.arm.dq
    if not _arm_may_violate(q.tolist(), dq.tolist(), limits):
        return None
    fast = np.abs(dq) > j.velocity
    if np.any(fast):
        i = int(np.argmax(np.abs(dq) - j.velocity))
        return (
            f"joint velocity: J{i + 1} {abs(dq[i]):.2f} rad/s"
            f" above the limit {j.velocity[i]:.2f} rad/s"
        )
    tol, v = limits.position_tolerance, limits.outward_speed
    below, above = j.lower - q, q - j.upper
    bad = (below > tol) | (above > tol) | ((below > 0) & (dq < -v)) | ((above > 0) & (dq > v))
    if np.any(bad):
        i = int(np.argmax(bad))
        return (
            f"joint position: J{i + 1} {q[i]:.3f} rad outside "
            f"[{j.lower[i]:.2f}, {j.upper[i]:.2f}] rad"
        )
    return None


def _arm_may_violate(q: list[float], dq: list[float], limits: SafetyLimits) -> bool:
    """The tests of `arm_violation` on plain floats (the same comparisons as its
    array ones): False when no joint trips, the case of nearly every tick."""
    _, _, velocity, lower, upper = _limit_lists(limits.joints)
    tol, v = limits.position_tolerance, limits.outward_speed
    for qi, dqi, vel, lo, hi in zip(q, dq, velocity, lower, upper, strict=True):
        below, above = lo - qi, qi - hi
        if (abs(dqi) > vel or below > tol or above > tol or (below > 0 and dqi < -v)
                or (above > 0 and dqi > v)):
            return True
    return False


def force_violation(state: RobotState, limits: SafetyLimits) -> str | None:
    force = state.ft.force
    f = math.sqrt(force.dot(force))  # np.linalg.norm of a vector, without its wrapper
    if f > limits.force_limit:
        return f"wrist force {f:.1f} N above the limit {limits.force_limit:.0f} N"
    return None


def strain_out_of_range(strain: StrainReading, limits: SafetyLimits) -> list[int]:
    lo, hi = limits.strain_range
    return [i for i, v in enumerate(strain.raw) if not lo <= v <= hi]


def _opens(mode: HandMode, value: float, motor: float) -> bool:
    if mode == HandMode.POSITION:  # a goal behind the motor (past the inner angle after breakaway)
        return value < motor - 1e-3
    if mode in (HandMode.VELOCITY, HandMode.TORQUE):
        return value < 0
    return mode == HandMode.IDLE


def guard_hand(
    cmd: HandCommand, hand: HandState, strain: StrainReading, limits: SafetyLimits
) -> tuple[HandCommand, str]:
    """The hand command with every finger whose strain is out of range stopped
    where it is (velocity 0) unless the command opens it; and a note naming them."""
    bad = strain_out_of_range(strain, limits)
    if not bad:
        return cmd, ""
    modes = list(cmd.mode)
    values = np.array(cmd.value, dtype=float)
    stopped = []
    motor = hand.motor_position()
    for i in bad:
        if not _opens(modes[i], float(values[i]), float(motor[i])):
            modes[i], values[i] = HandMode.VELOCITY, 0.0
            stopped.append(i)
    lo, hi = limits.strain_range
    note = "; ".join(
        f"strain {FINGERS[i]} {strain.raw[i]} outside {lo}..{hi}: "
        + ("finger stopped" if i in stopped else "finger opening")
        for i in bad
    )
    if not stopped:
        return cmd, note
    if all(map(math.isfinite, values.tolist())) and all(type(m) is HandMode for m in modes):
        # the command's checked fields with finite values and modes changed: as the
        # constructor would build it, without checking it again
        values.setflags(write=False)
        guarded = HandCommand.trusted(mode=tuple(modes), value=values, max_velocity=cmd.max_velocity,
                                      max_torque=cmd.max_torque)
    else:
        guarded = HandCommand(
            mode=tuple(modes),  # type: ignore[arg-type]
            value=values,
            max_velocity=cmd.max_velocity,
            max_torque=cmd.max_torque,
        )
    return guarded, note
