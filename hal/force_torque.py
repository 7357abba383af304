"""The wrist force/torque sensor (a CAN puck between wrist and hand)."""

from __future__ import annotations

import abc
from dataclasses import dataclass

from hal._values import FloatArray, frozen_vector


@dataclass(frozen=True)
class Wrench:
    """Force [N] and torque [N m] in the sensor frame."""

    force: FloatArray
    torque: FloatArray

    def __post_init__(self) -> None:
        object.__setattr__(self, "force", frozen_vector("ft.force", self.force, 3))
        object.__setattr__(self, "torque", frozen_vector("ft.torque", self.torque, 3))


class ForceTorqueSensor(abc.ABC):
    """A 6-axis force/torque sensor.

    The reading is what the tool side exerts on the sensor, in the sensor frame,
    minus the last tare: the hand's own weight and inertia are in it until tared.
    """

    @abc.abstractmethod
    def read(self) -> Wrench:
        """The newest reading, tare subtracted."""

    @abc.abstractmethod
    def tare(self) -> None:
        """Make the current load the zero of later readings."""
