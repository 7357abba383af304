"""The driver's joint servo: it carries the arm between the controller's updates.

The controller may run slower than the driver (the WAM's 500 Hz): it then sends a
joint reference (`hal.messages.JointReference`: angles, velocities and
accelerations at the time of the state it answers, and the servo's gains), and on
every driver period this servo computes

    tau = tau_ff + M(q) ddq_r + C(q, dq) + g(q) + kp (q_r - q) + kd (dq_r - dq)

from the robot's own model (`robot_model.dynamics`, arm and hand, no world: one
recursive Newton-Euler pass) at the newest measured state, with the reference carried forward in time from the state
it was computed at (constant acceleration, t the time since that state):

    q_r = q + dq t + ddq t^2 / 2,   dq_r = dq + ddq t,   ddq_r = ddq.

That is libbarrett's and libfranka's split: gravity and the joint loop in the
real-time loop, the task-space controller above it. A reference older than
`max_extrapolation` stops being carried forward: the servo then holds the
reference's angles at that time with zero velocity (it brakes the arm toward
them) until a newer reference comes or the watchdog puts the driver in HOLD.
"""

from __future__ import annotations

import numpy as np

from grasp_hal.hal.driver import RobotState
from grasp_hal.hal.messages import JointReference
from grasp_hal.robot_model.dynamics import RobotModel


class JointServo:
    """Tracks the newest joint reference; one per driver, called from its loop thread.

    Args:
        period: the driver's control period [s].
        max_extrapolation: longest time a reference is carried forward [s].
        model: the robot's model (a new one by default).
    """

    def __init__(self, period: float, max_extrapolation: float, model: RobotModel | None = None) -> None:
        self.period = float(period)
        self.max_extrapolation = float(max_extrapolation)
        self.model = model or RobotModel()
        self._ref: JointReference | None = None
        self._tau_ff: np.ndarray | None = None
        self._seq = 0
        self._stiff = self._moving = self._accel = False

    @property
    def active(self) -> bool:
        return self._ref is not None

    def set(self, ref: JointReference, tau_ff: np.ndarray, seq: int) -> None:
        """The reference of the command answering state `seq`, with its feedforward torque."""
        self._ref, self._tau_ff, self._seq = ref, tau_ff, seq
        # the terms a reference leaves out, found once: a velocity reference has no
        # stiffness, a hold no velocity and no acceleration
        self._stiff = bool(ref.kp.any())
        self._moving = bool(ref.dq.any() or ref.ddq.any())
        self._accel = bool(ref.ddq.any())

    def clear(self) -> None:
        self._ref = self._tau_ff = None

    def age(self, now_seq: int) -> float:
        """Time since the state the reference answers [s], at the newest state `now_seq`."""
        return (now_seq - self._seq) * self.period

    def torque(self, robot: RobotState, now_seq: int) -> np.ndarray:
        """The torque for the period after state `now_seq` (measured as `robot`); not clamped."""
        ref, tau_ff = self._ref, self._tau_ff
        assert ref is not None and tau_ff is not None, "JointServo.torque before set()"
        t = self.age(now_seq)
        q, dq = robot.arm.q, robot.arm.dq
        if t > self.max_extrapolation:  # late: hold where the reference was at the bound, brake
            tb = self.max_extrapolation
            q_r = ref.q + ref.dq * tb + ref.ddq * (0.5 * tb * tb) if self._moving else ref.q
            return tau_ff + self.model.inverse_dynamics(q, dq, None, robot.hand) + ref.kp * (q_r - q) - ref.kd * dq
        tau = tau_ff + self.model.inverse_dynamics(q, dq, ref.ddq if self._accel else None, robot.hand)
        if self._stiff:
            q_r = ref.q + ref.dq * t + ref.ddq * (0.5 * t * t) if self._moving else ref.q
            tau = tau + ref.kp * (q_r - q)
        if self._accel:
            return tau + ref.kd * (ref.dq + ref.ddq * t - dq)
        return tau + ref.kd * (ref.dq - dq)
