"""The driver process's config, and the HAL driver built from it (checked before any session opens)."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any

from grasp_hal.hal.driver import Driver, create_driver
from grasp_hal.hal.errors import ConfigurationError
from grasp_hal.hal.simulation import SimulatedTrials
from grasp_hal.runtime.driver_core import CLOCKS
from grasp_hal.runtime.latency import DEFAULT_COMMAND_LATENCY
from grasp_hal.services.keys import Keys
from grasp_hal.services.zenoh_config import DEFAULT_ENDPOINT, ZenohConfig

# the driver renders offscreen (sim/video) without a display: the processes that start it
# pass this on (the driver itself sets it before it imports mujoco, in driver_node)
os.environ.setdefault("MUJOCO_GL", "egl")

EXIT_CONFIG = 2
EXIT_DRIVER = 3


@dataclass(frozen=True)
class DriverNodeConfig:
    """Config of the driver process.

    Attributes:
        robot: robot id (the ``grasp/<robot>/`` prefix).
        driver: registered HAL driver name (``sim``, ``barrett``).
        driver_config: keyword config of the driver (e.g. the sim's ``object``).
        clock: ``realtime`` (wall-clock ticks) or ``lockstep`` (wait for each command).
        watchdog_ms: longest time without a fresh command while ACTIVE [ms]; None: 10 ms
            at the driver's rate, plus the controller's extra periods when it runs slower
            (`runtime.driver_core.default_watchdog`).
        controller_rate: the controller's rate [Hz], a whole fraction of the driver's
            (the driver publishes a state every that many periods and its joint servo
            carries the arm between the commands); None: the driver's rate.
        lockstep_wait_s: longest wait for the command answering a state (lockstep) [s].
        lockstep_resend_s: re-publish the state after this long without its command
            (lockstep; a state or command dropped under load would stall the pair) [s].
        command_latency: simulated command latency [s] (`services.latency`); None: the
            sim's default, one period; a real robot's driver takes none (its latency is real).
        latency_jitter: probability that a simulated command acts one period later still.
        force_limit_n: wrist force magnitude that forces HOLD [N].
        position_tolerance: joint range overshoot that forces HOLD [rad].
        supervised: HOLD, then exit, when the parent supervisor disappears.
        orphan_grace_s: time in HOLD before exiting once orphaned [s].
        nice: scheduling priority change at start (negative: more CPU; needs privileges).
        zenoh: how to join the network.
    """

    robot: str = "wam0"
    driver: str = "sim"
    driver_config: dict[str, Any] = field(default_factory=dict)
    clock: str = "realtime"
    watchdog_ms: float | None = None
    controller_rate: float | None = None
    lockstep_wait_s: float = 2.0
    lockstep_resend_s: float = 0.05
    command_latency: float | None = None
    latency_jitter: float = 0.0
    force_limit_n: float = 80.0
    position_tolerance: float = 0.05
    supervised: bool = False
    orphan_grace_s: float = 1.0
    nice: int = 0
    zenoh: ZenohConfig = field(
        default_factory=lambda: ZenohConfig(
            mode="peer", listen=("tcp/127.0.0.1:0",), connect=(DEFAULT_ENDPOINT,)
        )
    )

    def __post_init__(self) -> None:
        Keys(self.robot)
        if self.clock not in CLOCKS:
            raise ValueError(f"clock: {self.clock!r} is not one of {list(CLOCKS)}")
        if not isinstance(self.driver_config, dict):
            raise ValueError("driver_config: expected a map of the driver's keyword arguments")
        for name, lo, hi in (
            ("lockstep_wait_s", 0.001, 60.0),
            ("lockstep_resend_s", 0.001, 60.0),
            ("force_limit_n", 1.0, 10_000.0),
            ("position_tolerance", 0.0, 1.0),
            ("orphan_grace_s", 0.0, 60.0),
            ("latency_jitter", 0.0, 0.99),
        ):
            v = getattr(self, name)
            if (
                isinstance(v, bool)
                or not isinstance(v, (int, float))
                or not math.isfinite(v)
                or not lo <= v <= hi
            ):
                raise ValueError(f"{name}: expected a number in [{lo}, {hi}], got {v!r}")
        for name, lo, hi in (("watchdog_ms", 1.0, 10_000.0), ("controller_rate", 1.0, 10_000.0)):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))
                                  or not math.isfinite(v) or not lo <= v <= hi):
                raise ValueError(f"{name}: expected a number in [{lo}, {hi}] (or null), got {v!r}")
        lat = self.command_latency
        if lat is not None and (
            isinstance(lat, bool) or not isinstance(lat, (int, float)) or not math.isfinite(lat) or lat < 0
        ):
            raise ValueError(f"command_latency: expected a number of seconds >= 0 (or null), got {lat!r}")


def simulated(driver: Driver) -> bool:
    """A simulated driver (it runs trials): the latency it models is ours to choose."""
    return isinstance(driver, SimulatedTrials)


def resolve_latency(config: DriverNodeConfig, driver: Driver) -> float:
    """The command latency to model [s]: the configured one or the sim's default; none
    for a real robot (refused if asked for: its latency is the real one)."""
    if not simulated(driver):
        if config.command_latency or config.latency_jitter:
            raise ConfigurationError(
                f"command_latency / latency_jitter: the {config.driver} driver's latency is real; "
                "only a simulated driver models one (leave them unset)"
            )
        return 0.0
    return DEFAULT_COMMAND_LATENCY if config.command_latency is None else float(config.command_latency)


def build_driver(config: DriverNodeConfig) -> Driver:
    """Create and configure the driver, or raise ConfigurationError with a clear message."""
    try:
        driver = create_driver(config.driver, **config.driver_config)
    except ImportError as exc:
        raise ConfigurationError(
            f"driver {config.driver!r}: its module cannot be imported ({exc}); "
            "is the package installed (pip install -e .)?"
        ) from None
    except TypeError as exc:
        raise ConfigurationError(f"driver {config.driver!r}: bad driver_config ({exc})") from None
    driver.configure()
    return driver
