"""The wrist force/torque sensor (a CAN puck between wrist and hand)."""

from __future__ import annotations

import abc
from dataclasses import dataclass

from ._values import FloatArray, frozen_vector, trusted


@dataclass(frozen=True)
class Wrench:
    """Force [N] and torque [N m] in the sensor frame."""

    force: FloatArray
    torque: FloatArray

    def __post_init__(self) -> None:
        object.__setattr__(self, "force", frozen_vector("ft.force", self.force, 3))
        object.__setattr__(self, "torque", frozen_vector("ft.torque", self.torque, 3))

    @classmethod
    def trusted(cls, force: FloatArray, torque: FloatArray) -> Wrench:
        """A Wrench of vectors already checked (`hal._values.trusted`), not checked again."""
        return trusted(cls, force=force, torque=torque)


class ForceTorqueSensor(abc.ABC):
    """A 6-axis force/torque sensor.

    The reading is the force and torque the arm applies to the hand through the
    sensor, in the sensor frame (z along the approach direction, out of the
    palm), minus the last tare: pushing the hand into a surface raises +z, and
    the hand's own weight and inertia are in it until tared.
    """

    @abc.abstractmethod
    def read(self) -> Wrench:
        """The newest reading, tare subtracted."""

    @abc.abstractmethod
    def tare(self) -> None:
        """Make the current load the zero of later readings."""
