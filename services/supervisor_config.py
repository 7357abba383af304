"""The stack's config (the supervisor's), and the configs of the driver and the controller it derives from it."""

from __future__ import annotations

from dataclasses import dataclass, field

from grasp_hal.runtime.settings import check_settings, setting
from grasp_hal.services.controller_config import ControllerNodeConfig, ControllerSettings
from grasp_hal.services.driver_config import DriverNodeConfig, DriverSettings
from grasp_hal.services.keys import Keys
from grasp_hal.services.zenoh_config import DEFAULT_ENDPOINT, ZenohConfig, local_endpoints


@dataclass(frozen=True)
class RecorderSettings:
    """A stack's recorder (``recorder``), which `grasp-hal launch` runs beside the supervisor.

    Attributes:
        path: the MCAP file to record state, commands and events into; None: no recorder.
    """

    path: str | None = None

    def __post_init__(self) -> None:
        if self.path is not None and (not isinstance(self.path, str) or not self.path):
            raise ValueError(f"path: expected a file name (or null), got {self.path!r}")


@dataclass(frozen=True)
class SupervisorConfig:
    """The stack's config: the supervisor's, and, through it, its children's (`grasp-hal
    launch --stack-config FILE` reads it from a file, its sections as nested maps).

    Attributes:
        robot: robot id.
        driver: the HAL driver, its loop's settings (``core``) and its limits.
        controller: the controller's primitives.
        recorder: the recording `grasp-hal launch` makes.
        listen: the router's endpoints (the launch endpoint).
        connect: further endpoints the router connects to (other routers).
        zenoh_config_file: JSON5 Zenoh config for every process (TLS, auth).
        child_config_files: per-child JSON5 Zenoh configs ("driver", "controller"),
            e.g. each with its own user/password behind a router with an ACL
            (`zenoh_config_file` is then the router's).
        child_mode: ``peer`` (direct driver-controller link) or ``client`` (all via the router).
        child_listen: what each peer child listens on.
        start_timeout_s: time for each child to come up [s].
        max_restarts: controller restarts allowed within `restart_window_s`.
        stop_timeout_s: time a child gets to exit after SIGTERM before SIGKILL [s].
        hung_s: a child whose token is gone this long while its process lives is killed [s].
        log_level: of the children.
        nice: priority change of the children (e.g. -10 on a loaded machine; needs root).
    """

    robot: str = "wam0"
    driver: DriverSettings = field(default_factory=DriverSettings)
    controller: ControllerSettings = field(default_factory=ControllerSettings)
    recorder: RecorderSettings = field(default_factory=RecorderSettings)
    listen: tuple[str, ...] = (DEFAULT_ENDPOINT,)
    connect: tuple[str, ...] = ()
    zenoh_config_file: str | None = None
    child_config_files: dict[str, str] = field(default_factory=dict)
    child_mode: str = "peer"
    child_listen: tuple[str, ...] = ("tcp/127.0.0.1:0",)
    start_timeout_s: float = setting(30.0, 0.1, 3600.0, "seconds")
    max_restarts: int = 5
    restart_window_s: float = setting(60.0, 0.1, 86_400.0, "seconds")
    stop_timeout_s: float = setting(5.0, 0.1, 600.0, "seconds")
    hung_s: float = setting(3.0, 0.1, 600.0, "seconds")
    log_level: str = setting("INFO", choices=("DEBUG", "INFO", "WARNING", "ERROR", "CRITICAL"))
    nice: int = 0

    def __post_init__(self) -> None:
        Keys(self.robot)
        for name, cls in (("driver", DriverSettings), ("controller", ControllerSettings),
                          ("recorder", RecorderSettings)):
            if not isinstance(getattr(self, name), cls):
                raise ValueError(f"{name}: expected a map of its settings, got {getattr(self, name)!r}")
        if self.child_mode not in ("peer", "client"):
            raise ValueError(f"child_mode: {self.child_mode!r} is not 'peer' or 'client'")
        if not self.listen:
            raise ValueError("listen: the supervisor needs an endpoint to listen on")
        for name, lo, hi in (("max_restarts", 0, 1000), ("nice", -20, 19)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
                raise ValueError(f"{name}: expected a whole number in [{lo}, {hi}], got {v!r}")
        check_settings(self)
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
            supervised=True,
            nice=self.nice,
            zenoh=self.child_zenoh("driver"),
        )

    def controller_node(self) -> ControllerNodeConfig:
        clock = self.driver.core.clock
        return ControllerNodeConfig(
            robot=self.robot,
            primitives=self.controller.primitives,
            dt=self.driver.control_period,
            # lockstep ticks as fast as the machine allows, and no faster: on a loaded
            # machine a tick can take long; a dead driver is still seen at once through
            # its liveliness token
            driver_lost_ms=100.0 if clock == "realtime" else 2000.0,
            supervised=True,
            nice=self.nice,
            clock=clock,
            zenoh=self.child_zenoh("controller"),
        )
