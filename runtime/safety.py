"""The driver node's last line of defence, as pure functions over HAL values.

Whatever the controller sends: torques are clamped to the arm's limits and
never non-finite; a joint too fast or beyond its range, or a wrist force above
the limit, asks for HOLD; a finger whose strain gauge leaves the safe range
stops closing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from grasp_hal.hal.arm import WAM7_LIMITS, JointLimits
from grasp_hal.hal.driver import RobotState
from grasp_hal.hal.hand import FINGERS, HandCommand, HandMode, HandState
from grasp_hal.hal.strain import RAW_SAFE_RANGE, StrainReading


@dataclass(frozen=True)
class SafetyLimits:
    """What the driver node enforces.

    Attributes:
        joints: joint position, velocity and torque limits.
        position_tolerance: how far beyond a joint limit the arm may be before
            HOLD [rad]; inside it, only moving further out trips.
        outward_speed: speed away from the range that trips inside the tolerance [rad/s].
        force_limit: largest wrist force magnitude [N].
        strain_range: raw strain counts outside which a finger stops closing.
        max_damping: largest joint velocity feedback gain a command may ask the
            driver to refresh every tick [N m s/rad]; larger gains are clamped
            (K dt / I must stay well under 2 for the lightest wrist inertia).
        max_stiffness: largest joint stiffness a joint reference may ask the driver's
            servo for [N m/rad]; larger gains are clamped (three times the controller's
            hold gains: K dt^2 / I stays well under 1 for the lightest wrist inertia).
    """

    joints: JointLimits = field(default_factory=lambda: WAM7_LIMITS)
    position_tolerance: float = 0.05
    outward_speed: float = 0.05
    force_limit: float = 80.0
    strain_range: tuple[int, int] = RAW_SAFE_RANGE
    max_damping: np.ndarray = field(
        default_factory=lambda: np.array([100.0, 100.0, 50.0, 50.0, 10.0, 10.0, 2.5])
    )
    max_stiffness: np.ndarray = field(
        default_factory=lambda: np.array([900.0, 1800.0, 600.0, 450.0, 60.0, 60.0, 12.0])
    )

    def __post_init__(self) -> None:
        for name in ("position_tolerance", "outward_speed", "force_limit"):
            v = getattr(self, name)
            if (
                isinstance(v, bool)
                or not isinstance(v, (int, float))
                or not math.isfinite(v)
                or v < 0
            ):
                raise ValueError(f"safety.{name}: expected a finite number >= 0, got {v!r}")
        kd = np.asarray(self.max_damping, dtype=float)
        if kd.shape != (7,) or not np.all(np.isfinite(kd)) or np.any(kd < 0):
            raise ValueError(
                f"safety.max_damping: expected 7 finite gains >= 0, got {self.max_damping!r}"
            )
        kp = np.asarray(self.max_stiffness, dtype=float)
        if kp.shape != (7,) or not np.all(np.isfinite(kp)) or np.any(kp < 0):
            raise ValueError(
                f"safety.max_stiffness: expected 7 finite gains >= 0, got {self.max_stiffness!r}"
            )
        lo, hi = self.strain_range
        if not 0 <= lo < hi <= 4095:
            raise ValueError(
                f"safety.strain_range: need 0 <= lo < hi <= 4095, got {self.strain_range}"
            )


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
