"""The supervisor's config, and the configs of the driver and the controller it derives from it."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from grasp_hal.runtime.driver_core import CLOCKS
from grasp_hal.services.controller_config import ControllerNodeConfig
from grasp_hal.services.driver_config import DriverNodeConfig
from grasp_hal.services.keys import Keys
from grasp_hal.services.zenoh_config import DEFAULT_ENDPOINT, ZenohConfig, local_endpoints


@dataclass(frozen=True)
class SupervisorConfig:
    """Config of the supervisor (and, through it, of its children).

    Attributes:
        robot: robot id.
        driver: HAL driver name; driver_config: its keyword config.
        clock: ``realtime`` or ``lockstep``.
        listen: the router's endpoints (the launch endpoint).
        connect: further endpoints the router connects to (other routers).
        zenoh_config_file: JSON5 Zenoh config for every process (TLS, auth).
        child_config_files: per-child JSON5 Zenoh configs ("driver", "controller"),
            e.g. each with its own user/password behind a router with an ACL
            (`zenoh_config_file` is then the router's).
        child_mode: ``peer`` (direct driver-controller link) or ``client`` (all via the router).
        child_listen: what each peer child listens on.
        primitives: registry of the controller (``module:ATTRIBUTE``).
        watchdog_ms, controller_rate, lockstep_wait_s, lockstep_resend_s, force_limit_n,
            command_latency, latency_jitter: passed to the driver (`DriverNodeConfig`).
        start_timeout_s: time for each child to come up [s].
        max_restarts: controller restarts allowed within `restart_window_s`.
        stop_timeout_s: time a child gets to exit after SIGTERM before SIGKILL [s].
        hung_s: a child whose token is gone this long while its process lives is killed [s].
        log_level: of the children.
        nice: priority change of the children (e.g. -10 on a loaded machine; needs root).
    """

    robot: str = "wam0"
    driver: str = "sim"
    driver_config: dict[str, Any] = field(default_factory=dict)
    clock: str = "realtime"
    listen: tuple[str, ...] = (DEFAULT_ENDPOINT,)
    connect: tuple[str, ...] = ()
    zenoh_config_file: str | None = None
    child_config_files: dict[str, str] = field(default_factory=dict)
    child_mode: str = "peer"
    child_listen: tuple[str, ...] = ("tcp/127.0.0.1:0",)
    primitives: str = "grasp_hal.control.primitives:PRIMITIVES"
    watchdog_ms: float | None = None
    controller_rate: float | None = None
    lockstep_wait_s: float = 2.0
    lockstep_resend_s: float = 0.05
    command_latency: float | None = None
    latency_jitter: float = 0.0
    force_limit_n: float = 80.0
    start_timeout_s: float = 30.0
    max_restarts: int = 5
    restart_window_s: float = 60.0
    stop_timeout_s: float = 5.0
    hung_s: float = 3.0
    log_level: str = "INFO"
    nice: int = 0

    def __post_init__(self) -> None:
        Keys(self.robot)
        if self.clock not in CLOCKS:
            raise ValueError(f"clock: {self.clock!r} is not one of {list(CLOCKS)}")
        if self.child_mode not in ("peer", "client"):
            raise ValueError(f"child_mode: {self.child_mode!r} is not 'peer' or 'client'")
        if not self.listen:
            raise ValueError("listen: the supervisor needs an endpoint to listen on")
        ZenohConfig(
            mode="router",
            listen=self.listen,
            connect=self.connect,
            config_file=self.zenoh_config_file,
        )

    def zenoh(self) -> ZenohConfig:
        return ZenohConfig(
            mode="router",
            listen=self.listen,
            connect=self.connect,
            config_file=self.zenoh_config_file,
        )

    def child_zenoh(self, name: str = "") -> ZenohConfig:
        listen = self.child_listen if self.child_mode == "peer" else ()
        return ZenohConfig(
            mode=self.child_mode,
            listen=listen,
            connect=local_endpoints(self.listen),
            config_file=self.child_config_files.get(name, self.zenoh_config_file),
        )

    def driver_node(self) -> DriverNodeConfig:
        return DriverNodeConfig(
            robot=self.robot,
            driver=self.driver,
            driver_config=self.driver_config,
            clock=self.clock,
            watchdog_ms=self.watchdog_ms,
            controller_rate=self.controller_rate,
            lockstep_wait_s=self.lockstep_wait_s,
            lockstep_resend_s=self.lockstep_resend_s,
            command_latency=self.command_latency,
            latency_jitter=self.latency_jitter,
            force_limit_n=self.force_limit_n,
            supervised=True,
            nice=self.nice,
            zenoh=self.child_zenoh("driver"),
        )

    def controller_node(self) -> ControllerNodeConfig:
        dt = float(self.driver_config.get("control_period", 0.002))
        return ControllerNodeConfig(
            robot=self.robot,
            primitives=self.primitives,
            dt=dt,
            # lockstep ticks as fast as the machine allows, and no faster: on a loaded
            # machine a tick can take long; a dead driver is still seen at once through
            # its liveliness token
            driver_lost_ms=100.0 if self.clock == "realtime" else 2000.0,
            supervised=True,
            nice=self.nice,
            clock=self.clock,
            zenoh=self.child_zenoh("controller"),
        )
