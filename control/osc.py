"""Velocity-based operational-space control of the hand (paper section 3.2.1).

Eq. 1 (Liegeois' resolved-rate control):
    dq_d = J+ xdot_d + lambda (I - J+ J) grad H(q)
with H a utility that keeps the joints away from their limits and the arm away
from singularities (manipulability). The null-space term alone cannot keep a
joint in its range when the task itself drives it out (a reach whose elbow
has drifted along the self-motion): within `limit_band` of a limit, a joint
moving toward it is weighted out of J+ (weighted least norm, Chan & Dubey
1995): J_W+ = W^-1 J^T (J W^-1 J^T)^-1 with W^-1 = (margin / band)^2 for it,
and the null-space term weighted alike (W^-1/2 (J W^-1/2)+ projector, W^-1
grad H), so the other joints take the motion up and it stops at the limit
instead of tripping the driver's. Elsewhere W = I and Eq. 1 is unchanged.

Eq. 2 (computed torque with velocity feedback):
    tau = M(q) ddq_d + C(q, dq) + g(q) + K_qd (dq_d - dq)
with ddq_d the (filtered) time derivative of dq_d.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.linalg import _umath_linalg

from grasp_hal.control import _fast
from grasp_hal.hal.arm import WAM7_LIMITS, WAM7_WORKING_VELOCITY
from grasp_hal.robot_model.dynamics import RobotModel


@dataclass
class OscGains:
    """Gains of Eq. 1-2.

    Attributes:
        k_qd: joint velocity feedback K_qd [N m s/rad].
        null_gain: lambda of Eq. 1 [1/s].
        damping: damped least-squares factor of J+ near singularities.
        accel_filter: time constant of the ddq_d differentiator [s].
        max_joint_speed: |dq_d| cap per joint [rad/s].
        limit_band: distance from a joint limit inside which a joint moving
            toward it is weighted out of the task [rad] (0: off).
    """

    k_qd: np.ndarray = field(default_factory=lambda: np.array([60.0, 60.0, 30.0, 30.0, 6.0, 6.0, 1.5]))
    null_gain: float = 0.5
    damping: float = 1e-3
    accel_filter: float = 0.02
    # OWD's working speeds, kept 10 % under the driver's 2.5 rad/s trip (the wrist's
    # working speed is the trip itself: a commanded 2.5 rad/s overshoots it)
    max_joint_speed: np.ndarray = field(
        default_factory=lambda: np.minimum(WAM7_WORKING_VELOCITY, 0.9 * WAM7_LIMITS.velocity))
    posture: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.7, 0.0, 2.0, 0.0, 0.4, 0.0]))
    posture_weight: float = 0.3
    limit_band: float = 0.15


_EYE = {n: np.eye(n) for n in (6, 7)}
for _e in _EYE.values():
    _e.setflags(write=False)


def _eye(n: int) -> np.ndarray:
    e = _EYE.get(n)
    return np.eye(n) if e is None else e


_isfinite = math.isfinite


def _inv(a: np.ndarray) -> np.ndarray:
    """``np.linalg.inv`` of a real square matrix: its LAPACK gufunc, called directly
    (the same result to the bit). A singular or non-finite matrix gives NaNs here:
    those callers check their result and go through `np.linalg.inv` for its error."""
    out: np.ndarray = _umath_linalg.inv(a, signature="d->d")
    return out


def _svd(a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``np.linalg.svd(a, full_matrices=False)`` of a real 2-D matrix, by its gufunc
    (the same result to the bit); on non-convergence (NaNs) numpy's for its error."""
    u, s, vt = _umath_linalg.svd_s(a, signature="d->ddd")
    if not all(map(_isfinite, s.tolist())):
        u, s, vt = np.linalg.svd(a, full_matrices=False)
    return u, s, vt


def damped_pinv(J: np.ndarray, damping: float) -> np.ndarray:
    """J^T (J J^T + damping I)^-1: the pseudo-inverse, damped near singularities."""
    return J.T @ np.linalg.inv(J @ J.T + damping * _eye(J.shape[0]))


def pinv(J: np.ndarray, rcond: float) -> np.ndarray:
    """``np.linalg.pinv(J, rcond=rcond)`` for a real 2-D `J`: numpy's own steps
    (SVD, singular values below ``rcond * max`` dropped), without its wrapper's
    generality; the result is the same to the bit (the inverted singular values by
    plain floats: the same IEEE comparisons and divisions as numpy's ufuncs)."""
    u, s, vt = _svd(J)
    sv = s.tolist()
    cutoff = rcond * max(sv)
    s_inv = np.array([1 / x if x > cutoff else 0.0 for x in sv])
    return np.matmul(vt.T, s_inv[:, np.newaxis] * u.T)


_MID = (WAM7_LIMITS.lower + WAM7_LIMITS.upper) / 2
_RANGE = WAM7_LIMITS.upper - WAM7_LIMITS.lower
_RANGE2 = _RANGE * _RANGE
_MID_L, _RANGE2_L = _MID.tolist(), _RANGE2.tolist()
_LOWER_L, _UPPER_L = WAM7_LIMITS.lower.tolist(), WAM7_LIMITS.upper.tolist()


def joint_limit_gradient(q: np.ndarray, lower: np.ndarray = WAM7_LIMITS.lower,
                         upper: np.ndarray = WAM7_LIMITS.upper) -> np.ndarray:
    """Gradient of H(q) = -sum ((q - mid)/(range))^2: pushes toward mid-range."""
    if lower is WAM7_LIMITS.lower and upper is WAM7_LIMITS.upper:
        mid, rng2 = _MID, _RANGE2
    else:
        mid = (lower + upper) / 2
        rng = upper - lower
        rng2 = rng * rng
    return -2.0 * (q - mid) / rng2 * 4.0


def limit_weights(q: np.ndarray, dq: np.ndarray, band: float,
                  lower: np.ndarray = WAM7_LIMITS.lower,
                  upper: np.ndarray = WAM7_LIMITS.upper) -> np.ndarray | None:
    """W^-1 of the weighted least-norm J+: (margin / band)^2 for a joint within
    `band` of a limit and moving (by `dq`) toward it, 0 at or past it, 1
    elsewhere; None when every joint has weight 1 (the usual case)."""
    if band <= 0:
        return None
    if lower is WAM7_LIMITS.lower and upper is WAM7_LIMITS.upper and type(q) is np.ndarray:
        # the usual case, no joint within the band, on plain floats (the same subtractions
        # and comparisons as below)
        ql = q.tolist()
        if len(ql) == len(_LOWER_L) and all(map(_isfinite, ql)) and min(
                min([a - lo for a, lo in zip(ql, _LOWER_L, strict=True)]),
                min([hi - a for a, hi in zip(ql, _UPPER_L, strict=True)])) >= band:
            return None
    to_lo, to_hi = q - lower, upper - q
    if min(to_lo.min(), to_hi.min()) >= band:
        return None
    margin = np.where(dq < 0, to_lo, np.where(dq > 0, to_hi, band))
    if margin.min() >= band:
        return None
    return _fast.clip(margin / band, 0.0, 1.0) ** 2


def _clip(x: float, lo: float, hi: float) -> float:
    """``np.clip`` of one number: numpy's comparisons in its order (a NaN passes)."""
    if x != x:
        return x
    y = x if x > lo else lo
    if y != y:
        return y
    return y if y < hi else hi


class OperationalSpaceController:
    """Turns a desired hand velocity screw into joint torques."""

    def __init__(self, robot: RobotModel, gains: OscGains | None = None, dt: float = 0.002) -> None:
        self.robot = robot
        self.gains = gains or OscGains()
        self.dt = dt
        self._dq_prev: np.ndarray | None = None
        self._ddq = np.zeros(7)
        self._damping_eye: tuple[float, np.ndarray] | None = None

    def reset(self) -> None:
        self._dq_prev = None
        self._ddq = np.zeros(7)

    def utility_gradient(self, q: np.ndarray) -> np.ndarray:
        g = self.gains
        if type(q) is np.ndarray and q.shape == (7,) and type(g.posture) is np.ndarray \
                and g.posture.shape == (7,):
            # joint_limit_gradient(q) + w (posture - q) on plain floats: numpy's elementwise
            # operations one by one, in its order (the same IEEE results)
            pw = g.posture_weight
            return np.array([(-2.0 * (a - m)) / r2 * 4.0 + pw * (p - a) for a, m, r2, p in
                             zip(q.tolist(), _MID_L, _RANGE2_L, g.posture.tolist(), strict=True)])
        return joint_limit_gradient(q) + g.posture_weight * (g.posture - q)

    def joint_velocity(self, q: np.ndarray, xdot: np.ndarray, point: np.ndarray | None = None) -> np.ndarray:
        """Eq. 1: joint velocities tracking the screw `xdot` = (v [m/s], w [rad/s]) at `point`."""
        J = self.robot.jacobian(point)
        g = self.gains
        # damped_pinv with the LAPACK inverse called directly (the same numbers)
        if J.shape[0] == 6:
            de = self._damping_eye
            if de is None or de[0] != g.damping:  # damping * I, computed once per damping
                de = self._damping_eye = (g.damping, g.damping * _EYE[6])
            Jp = J.T @ _inv(J @ J.T + de[1])
        else:
            Jp = damped_pinv(J, g.damping)
        # the exact projector, so the utility term never moves the hand
        null = _eye(7) - pinv(J, rcond=1e-6) @ J
        grad = self.utility_gradient(q)
        dq = Jp @ xdot + g.null_gain * null @ grad
        w_inv = limit_weights(q, dq, g.limit_band)
        if w_inv is not None:  # near a limit: the other joints take up the task
            JW = J * w_inv
            Jp = JW.T @ _inv(JW @ J.T + g.damping * _eye(J.shape[0]))
            # and the null-space motion too: the weighted projector on the weighted
            # gradient (the plain one drove a weighted-out joint on into its limit)
            sw = np.sqrt(w_inv)
            null_w = _eye(7) - (sw[:, None] * pinv(J * sw, rcond=1e-6)) @ J
            dq = Jp @ xdot + g.null_gain * null_w @ (w_inv * grad)
        # keep the direction, scale the whole vector under the working speeds
        dql = dq.tolist()
        if not all(map(_isfinite, dql)):  # a singular inverse (NaNs): numpy's way, for its error
            return self._joint_velocity_np(q, xdot, point)
        try:
            scale = max([abs(a) / b for a, b in zip(dql, g.max_joint_speed.tolist(), strict=True)])
        except ZeroDivisionError:  # a zero speed cap: numpy's inf
            scale = (np.abs(dq) / g.max_joint_speed).max()
        if scale > 1.0:
            dq = dq / scale
        return dq

    def _joint_velocity_np(self, q: np.ndarray, xdot: np.ndarray, point: np.ndarray | None = None) -> np.ndarray:
        """`joint_velocity` with numpy's own inverse (its LinAlgError on a singular matrix)."""
        J = self.robot.jacobian(point)
        Jp = damped_pinv(J, self.gains.damping)
        null = _eye(7) - pinv(J, rcond=1e-6) @ J
        grad = self.utility_gradient(q)
        dq = Jp @ xdot + self.gains.null_gain * null @ grad
        w_inv = limit_weights(q, dq, self.gains.limit_band)
        if w_inv is not None:
            JW = J * w_inv
            Jp = JW.T @ np.linalg.inv(JW @ J.T + self.gains.damping * _eye(J.shape[0]))
            sw = np.sqrt(w_inv)
            null_w = _eye(7) - (sw[:, None] * pinv(J * sw, rcond=1e-6)) @ J
            dq = Jp @ xdot + self.gains.null_gain * null_w @ (w_inv * grad)
        scale = (np.abs(dq) / self.gains.max_joint_speed).max()
        if scale > 1.0:
            dq = dq / scale
        return dq

    def acceleration(self, dq_d: np.ndarray) -> np.ndarray:
        """ddq_d of Eq. 2: the time derivative of successive `dq_d`, low-pass filtered."""
        if self._dq_prev is None:
            self._dq_prev = dq_d.copy()
        raw = (dq_d - self._dq_prev) / self.dt
        a = self.dt / (self.gains.accel_filter + self.dt)
        self._ddq = (1 - a) * self._ddq + a * raw
        self._dq_prev = dq_d.copy()
        return self._ddq

    def torque(self, q: np.ndarray, dq: np.ndarray, dq_d: np.ndarray) -> np.ndarray:
        """Eq. 2 (after `robot.update(q, dq, ...)`)."""
        ddq = self.acceleration(dq_d)
        M = self.robot.mass_matrix()
        return M @ ddq + self.robot.bias() + self.gains.k_qd * (dq_d - dq)

    def step(self, q: np.ndarray, dq: np.ndarray, xdot: np.ndarray,
             point: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Eq. 1 then Eq. 2; returns (tau, dq_d). `robot.update` must have been called."""
        dq_d = self.joint_velocity(q, xdot, point)
        return self.torque(q, dq, dq_d), dq_d


def pose_error(pos: np.ndarray, rot: np.ndarray, pos_d: np.ndarray, rot_d: np.ndarray) -> np.ndarray:
    """6-vector (position error; orientation error as a rotation vector), base frame."""
    r_err = rot_d @ rot.T
    angle = np.arccos(_clip((r_err.trace() - 1) / 2, -1.0, 1.0))
    if angle < 1e-9:
        w = np.zeros(3)
    else:
        w = angle / (2 * np.sin(angle)) * np.array(
            [r_err[2, 1] - r_err[1, 2], r_err[0, 2] - r_err[2, 0], r_err[1, 0] - r_err[0, 1]]
        )
    return np.concatenate([pos_d - pos, w])
