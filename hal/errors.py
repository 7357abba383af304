"""The exception root of the HAL and the errors every driver raises."""


class HalError(Exception):
    """Root of every error raised by a HAL device or driver."""


class ConfigurationError(HalError):
    """A driver or device could not be configured (bad config, missing bus, ...)."""


class NotActiveError(HalError):
    """A command was sent to a device that is not ACTIVE."""


class LimitError(HalError):
    """A value is outside what the device accepts (and could not be clamped)."""


class MessageError(HalError, ValueError):
    """A wire message does not decode; the message names the offending field."""
