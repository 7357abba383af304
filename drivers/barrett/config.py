"""The Barrett driver's keyword config, validated up front.

Every error is a `ConfigurationError` naming the field, the value and what is
allowed, so a typo in a launch file fails at construction, not on the robot.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import can

from grasp_hal.drivers.barrett.can_bus import BUS_PROVIDERS, ENV_CAN_INTERFACE, IFNAME_MAX
from grasp_hal.hal.arm import N_JOINTS, WAM7_HOME, WAM7_LIMITS
from grasp_hal.hal.errors import ConfigurationError

_IFNAME = re.compile(r"^[A-Za-z0-9_.:-]+$")
#: A channel of a non-SocketCAN backend: no spaces or control characters.
_CHANNEL = re.compile(r"^[^\s]{1,64}$")
#: Environment variable naming the python-can backend when the config does not.
ENV_CAN_BACKEND = "GRASP_HAL_CAN_BACKEND"
#: `can_bus` when the driver opens a CAN adapter (the alternatives: `BUS_PROVIDERS`).
REAL_BUS = "adapter"


@dataclass(frozen=True)
class BarrettConfig:
    """Validated driver settings.

    Attributes:
        can_bus: ``"adapter"`` opens the adapter below; ``"emulator"`` starts
            the emulated WAM (sim_driver.wam_emulator) on a fresh python-can
            ``virtual`` channel instead.
        can_bus_options: keyword options of the ``"emulator"`` bus.
        can_backend: python-can interface of the adapter, e.g. ``socketcan``,
            ``pcan``, ``virtual`` (config, else env ``GRASP_HAL_CAN_BACKEND``,
            else ``socketcan``).
        can_interface: the backend's channel: the SocketCAN interface, e.g.
            ``can0``, or ``PCAN_USBBUS1`` (config, else env
            ``GRASP_HAL_CAN_INTERFACE``, else ``can0``).
        can_interface_source: where `can_interface` came from, for messages.
        control_period: one bus cycle [s]; libbarrett and OWD run 500 Hz.
        reply_timeout: how long a cycle waits for the pucks' replies [s].
        configure_timeout: wait for one reply during configure [s] (libbarrett
            waits 50 ms for a waking puck).
        wake_up_time: wait after waking pucks from their monitor [s]
            (libbarrett ``Puck::WAKE_UP_TIME``, 1 s).
        hand_period: how often hand positions, strain and modes are polled [s]
            (OWD publishes the hand at 40 Hz).
        safety_period: how often the safety module's mode is polled [s].
        max_silence: how long a polled puck may stay silent before the cycle
            fails [s] (beyond its own poll period).
        home: the joint angles the arm is in when it is zeroed [rad].
        zero_at_home: if the safety module says the WAM is not zeroed, define
            the current pose as `home` (only when it really is there).
        tare_on_configure: tare the F/T sensor once configured (libbarrett does).
        ft_accel: also poll the F/T's accelerometer (once per hand poll period).
        hand_tstop_ms: write this TSTOP [ms] to the hand pucks; None keeps theirs.
        max_hand_writes_per_cycle: hand property writes sent per cycle, so a
            hand command never crowds out the arm's frames.
    """

    can_bus: str = REAL_BUS
    can_bus_options: Mapping[str, Any] | None = None
    can_backend: str = "socketcan"
    can_interface: str = "can0"
    can_interface_source: str = "default"
    control_period: float = 0.002
    reply_timeout: float = 0.0015
    configure_timeout: float = 0.05
    wake_up_time: float = 1.0
    hand_period: float = 0.025
    safety_period: float = 0.1
    max_silence: float = 0.1
    home: tuple[float, ...] = tuple(float(x) for x in WAM7_HOME)
    zero_at_home: bool = False
    tare_on_configure: bool = True
    ft_accel: bool = False
    hand_tstop_ms: int | None = None
    max_hand_writes_per_cycle: int = 2

    @property
    def hand_every(self) -> int:
        """Cycles per hand poll: P, SG, MODE in turn, then the safety slot, then free."""
        return max(4, round(self.hand_period / self.control_period))

    @property
    def safety_every(self) -> int:
        """Hand polls per safety-module poll."""
        return max(1, round(self.safety_period / (self.hand_every * self.control_period)))

    @classmethod
    def field_names(cls) -> list[str]:
        """The keys a caller may pass (`can_interface_source` is derived)."""
        return [f.name for f in fields(cls) if f.name != "can_interface_source"]

    @classmethod
    def from_kwargs(
        cls, config: Mapping[str, Any], environ: Mapping[str, str] | None = None
    ) -> BarrettConfig:
        """Validate keyword config into a BarrettConfig.

        Args:
            config: the driver's keyword arguments.
            environ: the environment (defaults to ``os.environ``).

        Raises:
            ConfigurationError: an unknown key or a bad value; names the field,
                the value and what is allowed.
        """
        env = os.environ if environ is None else environ
        allowed = cls.field_names()
        unknown = sorted(set(config) - set(allowed))
        if unknown:
            raise ConfigurationError(
                f"barrett driver: unknown config {unknown}; allowed: {sorted(allowed)}"
            )
        d = cls()
        if "can_interface" in config:
            iface, source = config["can_interface"], "config `can_interface`"
        elif env.get(ENV_CAN_INTERFACE):
            iface, source = env[ENV_CAN_INTERFACE], f"env {ENV_CAN_INTERFACE}"
        else:
            iface, source = d.can_interface, "default"
        if "can_backend" in config:
            backend, backend_source = config["can_backend"], "config `can_backend`"
        elif env.get(ENV_CAN_BACKEND):
            backend, backend_source = env[ENV_CAN_BACKEND], f"env {ENV_CAN_BACKEND}"
        else:
            backend, backend_source = d.can_backend, "default"
        _check_backend(backend, backend_source)
        if backend == "socketcan":
            _check_ifname(iface, source)
        else:
            _check_channel(iface, source, backend)
        bus = config.get("can_bus", d.can_bus)
        buses = [REAL_BUS, *sorted(BUS_PROVIDERS)]
        if bus not in buses:
            raise ConfigurationError(f"barrett driver: can_bus={bus!r} is invalid; allowed: {buses}")
        options = config.get("can_bus_options")
        if options is not None and (bus == REAL_BUS or not isinstance(options, Mapping)):
            raise ConfigurationError(
                f"barrett driver: can_bus_options={options!r} is invalid; allowed: a map of "
                f"the emulator's options (with can_bus='emulator'), or none"
            )

        def num(name: str, lo: float, hi: float) -> float:
            return _number(name, config.get(name, getattr(d, name)), lo, hi)

        period = num("control_period", 0.0005, 0.02)
        cfg = cls(
            can_bus=bus,
            can_bus_options=dict(options) if options is not None else None,
            can_backend=backend,
            can_interface=iface,
            can_interface_source=source,
            control_period=period,
            reply_timeout=num("reply_timeout", 0.0001, period),
            configure_timeout=num("configure_timeout", 0.001, 2.0),
            wake_up_time=num("wake_up_time", 0.0, 10.0),
            hand_period=num("hand_period", 4 * period, 1.0),
            safety_period=num("safety_period", 4 * period, 5.0),
            max_silence=num("max_silence", 2 * period, 5.0),
            home=_home(config.get("home", d.home)),
            zero_at_home=_flag("zero_at_home", config.get("zero_at_home", d.zero_at_home)),
            tare_on_configure=_flag(
                "tare_on_configure", config.get("tare_on_configure", d.tare_on_configure)
            ),
            ft_accel=_flag("ft_accel", config.get("ft_accel", d.ft_accel)),
            hand_tstop_ms=_optional_int("hand_tstop_ms", config.get("hand_tstop_ms"), 1, 10000),
            max_hand_writes_per_cycle=int(
                _number(
                    "max_hand_writes_per_cycle",
                    config.get("max_hand_writes_per_cycle", d.max_hand_writes_per_cycle),
                    1,
                    32,
                    integer=True,
                )
            ),
        )
        return cfg


def _check_backend(value: Any, source: str) -> None:
    if value not in can.VALID_INTERFACES:
        raise ConfigurationError(
            f"barrett driver: can_backend={value!r} (from {source}) is invalid; allowed: "
            f"a python-can interface, one of {sorted(can.VALID_INTERFACES)}"
        )


def _check_channel(value: Any, source: str, backend: str) -> None:
    if not isinstance(value, str) or not _CHANNEL.match(value):
        raise ConfigurationError(
            f"barrett driver: can_interface={value!r} (from {source}) is invalid for "
            f"can_backend {backend!r}; allowed: a channel name of 1-64 characters without "
            f"spaces, e.g. 'PCAN_USBBUS1'"
        )


def _check_ifname(value: Any, source: str) -> None:
    if not isinstance(value, str) or not value:
        raise ConfigurationError(
            f"barrett driver: can_interface={value!r} (from {source}) is invalid; "
            f"allowed: a non-empty interface name such as 'can0'"
        )
    if len(value) > IFNAME_MAX or not _IFNAME.match(value):
        raise ConfigurationError(
            f"barrett driver: can_interface={value!r} (from {source}) is invalid; allowed: "
            f"at most {IFNAME_MAX} characters of letters, digits and _ . : -"
        )


def _number(name: str, value: Any, lo: float, hi: float, integer: bool = False) -> float:
    kind = "an integer" if integer else "a number"
    ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    if ok and integer:
        ok = float(value).is_integer()
    if not ok or not math.isfinite(value) or not lo <= value <= hi:
        raise ConfigurationError(
            f"barrett driver: {name}={value!r} is invalid; allowed: {kind} in [{lo:g}, {hi:g}]"
        )
    return float(value)


def _flag(name: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise ConfigurationError(
            f"barrett driver: {name}={value!r} is invalid; allowed: true or false"
        )
    return value


def _optional_int(name: str, value: Any, lo: int, hi: int) -> int | None:
    if value is None:
        return None
    return int(_number(name, value, lo, hi, integer=True))


def _home(value: Any) -> tuple[float, ...]:
    try:
        vals = tuple(float(x) for x in value)
    except (TypeError, ValueError):
        vals = ()
    lo, hi = WAM7_LIMITS.lower, WAM7_LIMITS.upper
    # Home sits on the joint stops, a little outside the manual's ranges (J4 3.13
    # vs 3.1), so allow a 0.1 rad margin rather than rejecting the real home.
    if (
        len(vals) != N_JOINTS
        or not all(math.isfinite(v) for v in vals)
        or any(not (lo[i] - 0.1 <= v <= hi[i] + 0.1) for i, v in enumerate(vals))
    ):
        raise ConfigurationError(
            f"barrett driver: home={value!r} is invalid; allowed: {N_JOINTS} joint angles [rad] "
            f"within the joint limits (+0.1 rad), e.g. {tuple(float(x) for x in WAM7_HOME)}"
        )
    return vals
