"""Hardware abstraction layer: device interfaces and frozen value types.

Everything here is in SI units (rad, rad/s, N m, N, s) except the fingertip
strain gauges, which the real hand reports as raw 12-bit counts and so do we.
Nothing in this package imports Zenoh or MuJoCo.
"""

from .errors import ConfigurationError, HalError, LimitError, MessageError, NotActiveError

__all__ = ["ConfigurationError", "HalError", "LimitError", "MessageError", "NotActiveError"]
