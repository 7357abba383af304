"""The controller process's config, and the primitive registry it names."""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass, field
from typing import Any

from grasp_hal.services.configs import ConfigError
from grasp_hal.services.keys import Keys
from grasp_hal.services.zenoh_config import DEFAULT_ENDPOINT, ZenohConfig

EXIT_CONFIG = 2
#: The controller's primitive registry by default.
PRIMITIVES = "grasp_hal.control.primitives:PRIMITIVES"


def check_primitives(spec: Any) -> None:
    if not isinstance(spec, str) or ":" not in spec:
        raise ValueError(f"primitives: expected 'module:ATTRIBUTE', got {spec!r}")


@dataclass(frozen=True)
class ControllerSettings:
    """A stack's controller (``controller``).

    Attributes:
        primitives: ``module:ATTRIBUTE`` of the primitive registry (name -> function).
    """

    primitives: str = PRIMITIVES

    def __post_init__(self) -> None:
        check_primitives(self.primitives)


@dataclass(frozen=True)
class ControllerNodeConfig:
    """Config of the controller process.

    Attributes:
        robot: robot id.
        primitives: ``module:ATTRIBUTE`` of the primitive registry (name -> function).
        dt: control period the engine integrates with [s] (the driver's).
        driver_lost_ms: no state this long during a goal aborts it [ms].
        arm_timeout_s: how long to wait for the driver to arm [s].
        supervised: exit when the parent supervisor disappears.
        nice: scheduling priority change at start (negative: more CPU; needs privileges).
        clock: the driver's clock (``realtime`` or ``lockstep``). On the lockstep
            clock a primitive's "look again" is awaited in the tick, before its
            command goes out: the driver, waiting for that command, answers at the
            state the look was asked at, so a trial does not depend on which of the
            two messages arrives first.
        zenoh: how to join the network.
    """

    robot: str = "wam0"
    primitives: str = PRIMITIVES
    dt: float = 0.002
    driver_lost_ms: float = 100.0
    arm_timeout_s: float = 2.0
    supervised: bool = False
    nice: int = 0
    clock: str = "realtime"
    zenoh: ZenohConfig = field(
        default_factory=lambda: ZenohConfig(
            mode="peer", listen=("tcp/127.0.0.1:0",), connect=(DEFAULT_ENDPOINT,)
        )
    )

    def __post_init__(self) -> None:
        Keys(self.robot)
        if self.clock not in ("realtime", "lockstep"):
            raise ValueError(f"clock: expected 'realtime' or 'lockstep', got {self.clock!r}")
        check_primitives(self.primitives)
        for name, lo, hi in (
            ("dt", 1e-4, 0.1),
            ("driver_lost_ms", 5.0, 60_000.0),
            ("arm_timeout_s", 0.05, 60.0),
        ):
            v = getattr(self, name)
            if (
                isinstance(v, bool)
                or not isinstance(v, (int, float))
                or not math.isfinite(v)
                or not lo <= v <= hi
            ):
                raise ValueError(f"{name}: expected a number in [{lo}, {hi}], got {v!r}")


def load_registry(spec: str) -> dict[str, Any]:
    module_name, _, attr = spec.partition(":")
    try:
        registry = getattr(importlib.import_module(module_name), attr)
    except (ImportError, AttributeError) as exc:
        raise ConfigError(f"primitives: cannot load {spec!r} ({exc})") from None
    if not isinstance(registry, dict) or not registry:
        raise ConfigError(f"primitives: {spec!r} is not a non-empty map of name -> primitive")
    return dict(registry)
