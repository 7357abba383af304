"""The Barrett WAM emulated at the CAN level, on a python-can ``virtual`` channel.

- `units`: the robot's side of the bus units (encoders, puck torques, F/T counts).
- `pucks`: the nodes' property stores and what each refuses; the safety module
  and its pendant.
- `hand`: hand pucks 11-14 over the sim's hand model; `ft`: the F/T puck's readings.
- `virtual`: a virtual bus end counting what it was sent (for lockstep).
- `emulator`: `WamEmulator`, the bus thread and the physics behind it.
- `bus`: `EmulatedWamBus`, what the driver's ``can_bus="emulator"`` opens.

The Barrett driver never imports this package; it is named in
`drivers.barrett.can_bus.BUS_PROVIDERS` and imported only when asked for.
"""

from grasp_hal.sim_driver.wam_emulator.emulator import FrameStats, WamEmulator

__all__ = ["FrameStats", "WamEmulator"]
