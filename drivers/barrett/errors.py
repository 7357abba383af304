"""Errors of the Barrett driver, all under `hal.errors.HalError`."""

from __future__ import annotations

from grasp_hal.hal.errors import ConfigurationError, HalError


class CanBusError(HalError):
    """Sending or receiving a CAN frame failed (bus off, interface down, ...)."""


class BusTimeoutError(HalError):
    """Pucks stopped answering during the bus cycle; the message names the nodes."""


class SafetyInterlockError(ConfigurationError):
    """The step needs a safety-module mode change that only a person may make.

    A subclass of `ConfigurationError` because it is raised by `configure()` and
    `activate()`, whose callers already handle that.
    """
