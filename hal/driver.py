"""A driver: the arm, hand, F/T sensor and strain gauges with one lifecycle.

Lifecycle (after ros2_control's): UNCONFIGURED -configure-> INACTIVE
-activate-> ACTIVE -deactivate-> INACTIVE; shutdown() -> FINALIZED from any
state. States are readable once INACTIVE; commands are refused unless ACTIVE.
"""

from __future__ import annotations

import abc
import importlib
from dataclasses import dataclass
from enum import Enum
from typing import Any

from .arm import Arm, ArmState
from .errors import ConfigurationError, NotActiveError
from .force_torque import ForceTorqueSensor, Wrench
from .hand import Hand, HandState
from .strain import StrainGauges, StrainReading

#: The WAM's control period [s]: its pucks' 500 Hz loop.
CONTROL_PERIOD = 0.002

class Lifecycle(Enum):
    UNCONFIGURED = "unconfigured"
    INACTIVE = "inactive"
    ACTIVE = "active"
    FINALIZED = "finalized"


@dataclass(frozen=True)
class RobotState:
    """One synchronous snapshot of every device, taken at time `t` [s]."""

    t: float
    arm: ArmState
    hand: HandState
    strain: StrainReading
    ft: Wrench


class Driver(abc.ABC):
    """The composition of the four devices with a lifecycle.

    Subclasses set `arm`, `hand`, `ft` and `strain` in `configure()` and
    implement `cycle()`, one control period of I/O.
    """

    arm: Arm
    hand: Hand
    ft: ForceTorqueSensor
    strain: StrainGauges
    control_period: float = CONTROL_PERIOD

    def __init__(self) -> None:
        self._lifecycle = Lifecycle.UNCONFIGURED

    @property
    def lifecycle(self) -> Lifecycle:
        return self._lifecycle

    def require_active(self, device: str) -> None:
        if self._lifecycle is not Lifecycle.ACTIVE:
            raise NotActiveError(
                f"{device}: command refused, driver is {self._lifecycle.value} (activate it first)"
            )

    def configure(self) -> None:
        if self._lifecycle is not Lifecycle.UNCONFIGURED:
            raise ConfigurationError(f"configure: driver is {self._lifecycle.value}, not unconfigured")
        self._on_configure()
        self._lifecycle = Lifecycle.INACTIVE

    def activate(self) -> None:
        if self._lifecycle is not Lifecycle.INACTIVE:
            raise ConfigurationError(f"activate: driver is {self._lifecycle.value}, not inactive")
        self._on_activate()
        self._lifecycle = Lifecycle.ACTIVE

    def deactivate(self) -> None:
        if self._lifecycle is Lifecycle.ACTIVE:
            self._on_deactivate()
            self._lifecycle = Lifecycle.INACTIVE

    def shutdown(self) -> None:
        if self._lifecycle is Lifecycle.ACTIVE:
            self._on_deactivate()
        if self._lifecycle is not Lifecycle.FINALIZED:
            self._on_shutdown()
        self._lifecycle = Lifecycle.FINALIZED

    def read(self) -> RobotState:
        """A snapshot of every device (the driver must be configured)."""
        if self._lifecycle in (Lifecycle.UNCONFIGURED, Lifecycle.FINALIZED):
            raise NotActiveError(f"read: driver is {self._lifecycle.value}")
        return RobotState(
            t=self.time(),
            arm=self.arm.read_state(),
            hand=self.hand.read_state(),
            strain=self.strain.read(),
            ft=self.ft.read(),
        )

    @abc.abstractmethod
    def time(self) -> float:
        """The driver's clock [s] (simulated time for the sim)."""

    @abc.abstractmethod
    def cycle(self) -> None:
        """One control period of I/O: send the pending commands, advance, read sensors."""

    @abc.abstractmethod
    def _on_configure(self) -> None: ...

    def _on_activate(self) -> None:
        """Hook: devices start accepting commands (reset them to the measured state)."""

    def _on_deactivate(self) -> None:
        """Hook: devices stop accepting commands and hold."""

    def _on_shutdown(self) -> None:
        """Hook: release the hardware or the simulator."""


#: Driver name -> "module:Class". Imported lazily so that choosing `barrett`
#: never loads MuJoCo and choosing `sim` never needs a CAN bus.
DRIVERS: dict[str, str] = {
    "sim": "grasp_hal.sim_driver.driver:SimDriver",
    # a factory: the plain driver on a CAN adapter, the one with trials on the emulator
    "barrett": "grasp_hal.drivers.barrett.emulated:create_barrett_driver",
}


def register_driver(name: str, target: str) -> None:
    """Make a driver class, or a factory returning a Driver (``"module:attr"``), available under `name`."""
    DRIVERS[name] = target


def create_driver(name: str, **config: Any) -> Driver:
    """Build the driver registered as `name` with its keyword config."""
    if name not in DRIVERS:
        raise ConfigurationError(f"driver: unknown driver {name!r}; available: {sorted(DRIVERS)}")
    module_name, _, cls_name = DRIVERS[name].partition(":")
    cls = getattr(importlib.import_module(module_name), cls_name)
    driver = cls(**config)
    if not isinstance(driver, Driver):
        raise ConfigurationError(f"driver: {DRIVERS[name]} is not a hal.driver.Driver")
    return driver
