"""The WAM 7-DOF as a `hal.arm.Arm`: joint torques out, joint positions in.

`command_torque` clamps to the joint torque limits, converts to puck torques
and keeps them for the next bus cycle (the driver sends them, group-broadcast);
what it returns is what the pucks will apply. A puck torque is 14 bits; when
one would saturate, its transmission block (J2/J3, J5/J6 differentials) is
scaled down as a whole, so no joint ever gets more than it asked for.
Velocities are differentiated from positions and low-pass filtered, as
libbarrett does (``joint_velocity_filter``, 180 rad/s in wam7w.conf).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np

from grasp_hal.drivers.barrett import conversions as cv
from grasp_hal.drivers.barrett.protocol import MAX_PUCK_TORQUE
from grasp_hal.hal.arm import N_JOINTS, WAM7_LIMITS, Arm, ArmCommand, ArmState, JointLimits

#: Cut-off of the joint velocity low-pass filter [rad/s] (wam7w.conf ``omega_p``).
VELOCITY_FILTER_OMEGA = 180.0


class _Gate(Protocol):
    def require_active(self, device: str) -> None: ...


class BarrettArm(Arm):
    """The arm pucks 1-7 seen through the WAM's cable transmission.

    Args:
        gate: what says whether commands are allowed (the driver).
        cts: counts per revolution of pucks 1-7.
        ipnm: puck torque units per motor N m of pucks 1-7.
        limits: joint limits; torque commands are clamped to ``limits.torque``.
    """

    def __init__(
        self,
        gate: _Gate,
        cts: Sequence[int],
        ipnm: Sequence[int],
        limits: JointLimits = WAM7_LIMITS,
    ) -> None:
        self.limits = limits
        self._gate = gate
        self._cts = np.asarray(cts, dtype=np.float64)
        self._ipnm = np.asarray(ipnm, dtype=np.float64)
        self._state = ArmState(q=np.zeros(N_JOINTS), dq=np.zeros(N_JOINTS))
        self._puck_torques = np.zeros(N_JOINTS, dtype=np.int64)
        self._last_t: float | None = None
        self.clamped = 0  # commands changed by clamping or puck saturation

    # ----------------------------------------------------------- hal.Arm

    def read_state(self) -> ArmState:
        return self._state

    def command_torque(self, command: ArmCommand) -> ArmCommand:
        self._gate.require_active("arm")
        tau = np.clip(command.tau, -self.limits.torque, self.limits.torque)
        clamped = bool(np.any(tau != command.tau))
        pt = cv.joint_torques_to_puck_torques(tau, self._ipnm)
        if np.any(np.abs(pt) > MAX_PUCK_TORQUE):
            # A puck would saturate: scale its transmission block down as a whole
            # and report the joint torques that produces (from the unrounded
            # values: rounding is below the pucks' resolution).
            pt = cv.limit_puck_torques(pt)
            tau = cv.puck_torques_to_joint_torques(pt, self._ipnm)
            clamped = True
        sent = cv.saturate_puck_torques(pt)
        self.clamped += clamped
        self._puck_torques = sent
        applied = ArmCommand(tau=tau)
        self._set_state(tau=applied.tau)
        return applied

    # ------------------------------------------------------ driver-facing

    @property
    def puck_torques(self) -> list[int]:
        """The torques [puck units] of pucks 1-7 the next cycle sends."""
        return [int(v) for v in self._puck_torques]

    @property
    def cts(self) -> list[int]:
        return [int(v) for v in self._cts]

    def reset(self) -> None:
        """Drop any command: zero torques (the arm has no measured torque to hold)."""
        self._puck_torques = np.zeros(N_JOINTS, dtype=np.int64)
        self._set_state(tau=np.zeros(N_JOINTS))

    def update_positions(self, counts: Sequence[int], t: float) -> None:
        """Take new puck positions [counts] measured at driver time `t` [s]."""
        q = cv.motor_counts_to_joint_positions(counts, self._cts)
        dq = self._state.dq
        if self._last_t is not None and t > self._last_t:
            dt = t - self._last_t
            raw = (q - self._state.q) / dt
            alpha = dt * VELOCITY_FILTER_OMEGA / (1.0 + dt * VELOCITY_FILTER_OMEGA)
            dq = dq + alpha * (raw - dq)
        if self._last_t is None or t > self._last_t:
            self._last_t = t
        self._set_state(q=q, dq=dq)

    def _set_state(
        self,
        q: np.ndarray | None = None,
        dq: np.ndarray | None = None,
        tau: np.ndarray | None = None,
    ) -> None:
        s = self._state
        self._state = ArmState(
            q=s.q if q is None else q,
            dq=s.dq if dq is None else dq,
            tau=s.tau if tau is None else tau,
        )
