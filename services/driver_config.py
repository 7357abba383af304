"""The driver process's config, and the HAL driver built from it (checked before any session opens)."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any

from grasp_hal.hal.driver import CONTROL_PERIOD, Driver, create_driver
from grasp_hal.hal.errors import ConfigurationError
from grasp_hal.hal.simulation import SimulatedTrials
from grasp_hal.runtime.core_config import CoreSettings
from grasp_hal.runtime.latency import DEFAULT_COMMAND_LATENCY
from grasp_hal.runtime.safety import SafetyLimits
from grasp_hal.runtime.settings import check_settings, setting
from grasp_hal.services.keys import Keys
from grasp_hal.services.zenoh_config import DEFAULT_ENDPOINT, ZenohConfig

# the driver renders offscreen (sim/video) without a display: the processes that start it
# pass this on (the driver itself sets it before it imports mujoco, in driver_node)
os.environ.setdefault("MUJOCO_GL", "egl")

EXIT_CONFIG = 2
EXIT_DRIVER = 3


@dataclass(frozen=True)
class DriverSettings:
    """A stack's driver (``driver``): the HAL driver, its loop and the limits it enforces.

    Attributes:
        name: registered HAL driver name (``sim``, ``barrett``).
        config: keyword config of the driver (e.g. the sim's ``object``).
        core: the loop's clock, watchdog, latency, controller rate and HOLD.
        limits: what the driver enforces whatever the controller sends.
    """

    name: str = "sim"
    config: dict[str, Any] = field(default_factory=dict)
    core: CoreSettings = field(default_factory=CoreSettings)
    limits: SafetyLimits = field(default_factory=SafetyLimits)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"name: expected a driver's name (sim, barrett), got {self.name!r}")
        if not isinstance(self.config, dict):
            raise ValueError("config: expected a map of the driver's keyword arguments")
        for name, cls in (("core", CoreSettings), ("limits", SafetyLimits)):
            if not isinstance(getattr(self, name), cls):
                raise ValueError(f"{name}: expected a map, got {getattr(self, name)!r}")
        period = self.config.get("control_period", CONTROL_PERIOD)
        if not isinstance(period, (int, float)) or isinstance(period, bool) or not 0 < period < 1:
            raise ValueError(f"config.control_period: expected seconds in (0, 1), got {period!r}")
        # the core's settings together, at the period and the sim's default latency (checked
        # again in the driver process with its real period and latency)
        core = self.core
        latency = DEFAULT_COMMAND_LATENCY if core.command_latency is None else core.command_latency
        try:
            core.core_config(float(period), self.limits, latency, core.latency_jitter)
        except ValueError as exc:
            raise ValueError(f"core.{exc}") from None

    @property
    def control_period(self) -> float:
        """The driver's period [s]: its config's ``control_period``, else the WAM's."""
        return float(self.config.get("control_period", CONTROL_PERIOD))


@dataclass(frozen=True)
class DriverNodeConfig:
    """Config of the driver process.

    Attributes:
        robot: robot id (the ``grasp/<robot>/`` prefix).
        driver: the driver, its loop's settings and its limits.
        supervised: HOLD, then exit, when the parent supervisor disappears.
        orphan_grace_s: time in HOLD before exiting once orphaned [s].
        nice: scheduling priority change at start (negative: more CPU; needs privileges).
        zenoh: how to join the network.
    """

    robot: str = "wam0"
    driver: DriverSettings = field(default_factory=DriverSettings)
    supervised: bool = False
    orphan_grace_s: float = setting(1.0, 0.0, 60.0, "seconds")
    nice: int = 0
    zenoh: ZenohConfig = field(
        default_factory=lambda: ZenohConfig(
            mode="peer", listen=("tcp/127.0.0.1:0",), connect=(DEFAULT_ENDPOINT,)
        )
    )

    def __post_init__(self) -> None:
        Keys(self.robot)
        if not isinstance(self.driver, DriverSettings):
            raise ValueError(f"driver: expected the driver's settings, got {self.driver!r}")
        check_settings(self)


def simulated(driver: Driver) -> bool:
    """A simulated driver (it runs trials): the latency it models is ours to choose."""
    return isinstance(driver, SimulatedTrials)


def resolve_latency(config: DriverNodeConfig, driver: Driver) -> float:
    """The command latency to model [s]: the configured one or the sim's default; none
    for a real robot (refused if asked for: its latency is the real one)."""
    core = config.driver.core
    if not simulated(driver):
        if core.command_latency or core.latency_jitter:
            raise ConfigurationError(
                f"driver.core.command_latency / latency_jitter: the {config.driver.name} driver's latency is "
                "real; only a simulated driver models one (leave them unset)"
            )
        return 0.0
    return DEFAULT_COMMAND_LATENCY if core.command_latency is None else float(core.command_latency)


def build_driver(config: DriverNodeConfig) -> Driver:
    """Create and configure the driver, or raise ConfigurationError with a clear message."""
    name = config.driver.name
    try:
        driver = create_driver(name, **config.driver.config)
    except ImportError as exc:
        raise ConfigurationError(
            f"driver {name!r}: its module cannot be imported ({exc}); "
            "is the package installed (pip install -e .)?"
        ) from None
    except TypeError as exc:
        raise ConfigurationError(f"driver {name!r}: bad driver.config ({exc})") from None
    driver.configure()
    return driver
