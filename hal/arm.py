"""The WAM 7-DOF arm: state, command, limits and the device interface.

Limits are the real robot's (Barrett manual, libbarrett ``wam7w.conf``, OWD);
see ``shared/reference/robot-facts.md``.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field

import numpy as np

from ._values import FloatArray, frozen_vector, trusted

N_JOINTS = 7


@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits of an arm.

    Attributes:
        lower: lowest joint position [rad].
        upper: highest joint position [rad].
        velocity: largest joint speed [rad/s].
        torque: largest joint torque magnitude [N m].
    """

    lower: FloatArray
    upper: FloatArray
    velocity: FloatArray
    torque: FloatArray

    def __post_init__(self) -> None:
        for name in ("lower", "upper", "velocity", "torque"):
            object.__setattr__(self, name, frozen_vector(name, getattr(self, name), N_JOINTS))
        if np.any(self.lower >= self.upper):
            raise ValueError("JointLimits: every lower limit must be below its upper limit")
        if np.any(self.velocity <= 0) or np.any(self.torque <= 0):
            raise ValueError("JointLimits: velocity and torque limits must be positive")


#: Barrett manual joint ranges, velocity limit of OWD (2.5 rad/s), and OWD's
#: expected mechanical torque maxima: the driver's last line of defence.
WAM7_LIMITS = JointLimits(
    lower=np.array([-2.6, -2.0, -2.8, -0.9, -4.76, -1.6, -3.0]),
    upper=np.array([2.6, 2.0, 2.8, 3.1, 1.24, 1.6, 3.0]),
    velocity=np.full(N_JOINTS, 2.5),
    torque=np.array([82.1, 109.5, 65.2, 31.2, 12.4, 12.4, 2.2]),
)

#: OWD's working joint speeds [rad/s], what controllers should plan with.
WAM7_WORKING_VELOCITY = np.array([0.75, 0.75, 2.0, 2.0, 2.5, 2.5, 2.5])
#: Home posture [rad] (arm folded, resting on its stops).
WAM7_HOME = np.array([0.0, -2.0, 0.0, 3.13, 0.0, 0.0, 0.0])
#: libbarrett's default joint-position gains.
WAM7_KP = np.array([900.0, 2500.0, 600.0, 500.0, 50.0, 50.0, 8.0])
WAM7_KD = np.array([10.0, 20.0, 5.0, 2.0, 0.5, 0.5, 0.05])


@dataclass(frozen=True)
class ArmState:
    """Measured arm state.

    Attributes:
        q: joint positions [rad].
        dq: joint velocities [rad/s].
        tau: joint torques applied by the motors [N m].
    """

    q: FloatArray
    dq: FloatArray
    tau: FloatArray = field(default_factory=lambda: np.zeros(N_JOINTS))

    def __post_init__(self) -> None:
        for name in ("q", "dq", "tau"):
            object.__setattr__(self, name, frozen_vector(f"arm.{name}", getattr(self, name), N_JOINTS))

    @classmethod
    def trusted(cls, q: FloatArray, dq: FloatArray, tau: FloatArray) -> ArmState:
        """An ArmState of vectors already checked (`hal._values.trusted`), not checked again."""
        return trusted(cls, q=q, dq=dq, tau=tau)


@dataclass(frozen=True)
class ArmCommand:
    """Joint torque command [N m], gravity compensation included (the arm adds none)."""

    tau: FloatArray

    def __post_init__(self) -> None:
        object.__setattr__(self, "tau", frozen_vector("arm.tau", self.tau, N_JOINTS))

    @classmethod
    def trusted(cls, tau: FloatArray) -> ArmCommand:
        """An ArmCommand of a torque already checked (`hal._values.trusted`), not checked again."""
        return trusted(cls, tau=tau)


class Arm(abc.ABC):
    """A torque-controlled serial arm."""

    limits: JointLimits

    @abc.abstractmethod
    def read_state(self) -> ArmState:
        """The newest measured state."""

    @abc.abstractmethod
    def command_torque(self, command: ArmCommand) -> ArmCommand:
        """Apply a torque command; returns what was applied after clamping to the limits.

        The driver node calls it on every tick while ACTIVE (a held-over command
        with its damping refreshed, between the controller's), so a device-side
        "no new torque" timeout does not see a lost controller: the node's own
        watchdog does.

        Raises:
            NotActiveError: the driver is not ACTIVE.
        """
