"""The wrist F/T sensor (node 8) and the fingertip strain gauges (hand pucks' SG)."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from grasp_hal.drivers.barrett import conversions as cv
from grasp_hal.drivers.barrett.conversions import FloatArray
from grasp_hal.hal.force_torque import ForceTorqueSensor, Wrench
from grasp_hal.hal.strain import RAW_UNLOADED, StrainGauges, StrainReading


class BarrettForceTorque(ForceTorqueSensor):
    """The F/T puck between wrist and hand.

    The sensor tares itself (a SET of its FT property to 0, as libbarrett's
    ``ForceTorqueSensor::tare``), so readings arrive already zeroed. Its frame
    is taken as the HAL's sensor frame as is: the axis signs of a mounted
    sensor have not been checked against hal.force_torque's convention.

    Args:
        send_tare: sends the tare request on the bus.
    """

    def __init__(self, send_tare: Callable[[], None]) -> None:
        self._send_tare = send_tare
        self._force = np.zeros(3)
        self._torque = np.zeros(3)
        self._wrench = Wrench(force=self._force, torque=self._torque)
        self._accel: FloatArray | None = None
        self.saturated = False  # the sensor's status byte flagged a gauge, last reading

    def read(self) -> Wrench:
        return self._wrench

    def tare(self) -> None:
        """Zero the sensor at its current load; the cached reading becomes zero too."""
        self._send_tare()
        self._force, self._torque = np.zeros(3), np.zeros(3)
        self._wrench = Wrench(force=self._force, torque=self._torque)

    @property
    def acceleration(self) -> FloatArray | None:
        """The accelerometer [m/s^2], if it has been polled (driver config ``ft_accel``)."""
        return self._accel

    def update(
        self,
        force_raw: Sequence[int] | None,
        torque_raw: Sequence[int] | None,
        status: Sequence[int | None] = (),
    ) -> None:
        """Take the raw int16 force and torque triplets (None: not received this cycle)."""
        if force_raw is not None:
            self._force = cv.ft_force_from_raw(force_raw)
        if torque_raw is not None:
            self._torque = cv.ft_torque_from_raw(torque_raw)
        self.saturated = any(bool(s) for s in status if s is not None)
        self._wrench = Wrench(force=self._force, torque=self._torque)

    def update_accel(self, raw: Sequence[int]) -> None:
        self._accel = cv.ft_accel_from_raw(raw)


class BarrettStrain(StrainGauges):
    """F1, F2, F3's fingertip strain gauges, raw 12-bit counts (hand pucks' SG)."""

    def __init__(self) -> None:
        self._reading = StrainReading((RAW_UNLOADED, RAW_UNLOADED, RAW_UNLOADED))

    def read(self) -> StrainReading:
        return self._reading

    def update(self, raw: Sequence[int]) -> None:
        """Take F1, F2, F3's raw SG values.

        Raises:
            MessageError: a value is not a 12-bit count (the reading is kept).
        """
        self._reading = cv.strain_reading_from_raw(raw)
