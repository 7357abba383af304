"""The Barrett WAM 7-DOF + BH8-280 hand + wrist F/T driver, over a CAN bus.

Layout (raw units never leave `conversions` and `protocol`):

- `config`: the validated keyword config; `errors`: the driver's errors.
- `can_bus`: the `CanBus` abstraction over python-can, and opening the configured bus
  (an adapter by `can_backend`/`can_interface`, or ``can_bus="emulator"``: the
  emulated WAM of `sim_driver.wam_emulator` on a python-can virtual channel).
- `protocol`: libbarrett's CAN framing: node/group ids, property ids, payloads.
- `conversions`: raw puck units <-> SI (encoders, torques, F/T, strain).
- `pucks`: request/reply over the bus, waking pucks.
- `safety`: the safety module's modes and which moves software may make.
- `arm`, `hand`, `sensors`: the HAL devices.
- `driver`: `BarrettDriver`, the lifecycle and the bus cycle.
"""

from grasp_hal.drivers.barrett.driver import BarrettDriver

__all__ = ["BarrettDriver"]
