"""`EmulatedWamBus`: the driver's end of a fresh virtual channel with a `WamEmulator` on it.

This is what the Barrett driver's ``can_bus="emulator"`` opens (by name, through
`drivers.barrett.can_bus.BUS_PROVIDERS`): a python-can ``virtual`` bus like any
other, whose shutdown also stops the emulator behind it. In lockstep (the
default) a send returns once the emulator has answered everything sent:
the emulator's thread then never misses the driver's 1.5 ms reply timeout,
however loaded the machine; without it the replies come when the thread gets
to them, and a late one is a missed reply, as on a bus that drops frames.
"""

from __future__ import annotations

import uuid
from typing import Any

import can
from can.interfaces.virtual import VirtualBus

from grasp_hal.drivers.barrett.protocol import GROUP_MASK
from grasp_hal.hal.errors import ConfigurationError
from grasp_hal.sim_driver.wam_emulator.emulator import WamEmulator

#: Longest wait of a lockstep read for the emulator [s]; a hung emulator then shows
#: as silent pucks instead of a hung driver.
LOCKSTEP_WAIT = 1.0


class EmulatedWamBus(VirtualBus):
    """A virtual bus to a `WamEmulator` started on a channel of its own.

    Args:
        control_period: the driver's cycle [s] (the emulator steps once a cycle).
        lockstep: a send waits for the emulator to answer it.
        **options: the emulator's options (`WamEmulator`: sim, safety_mode, ...).
    """

    def __init__(self, control_period: float = 0.002, lockstep: bool = True, **options: Any) -> None:
        self._is_shutdown = True  # until the bus is up: a failed start has nothing to shut down
        if not isinstance(lockstep, bool):
            raise ConfigurationError(f"wam emulator: lockstep={lockstep!r} is invalid; allowed: true or false")
        self.lockstep = lockstep
        channel = f"wam-emulator-{uuid.uuid4().hex[:12]}"
        self.emulator = WamEmulator(channel, control_period=control_period, **options)
        # the driver's end takes replies only (standard frames to a group), as on an adapter
        super().__init__(
            channel=channel,
            can_filters=[{"can_id": GROUP_MASK, "can_mask": GROUP_MASK, "extended": False}],
        )
        self.emulator.start()

    @property
    def world(self) -> WamEmulator:
        """The simulated world behind the bus (`hal.simulation.SimulatedTrials`): its trials."""
        return self.emulator

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        super().send(msg, timeout)
        if self.lockstep:
            # wait here, not when reading: the driver's reply deadline starts after its sends
            self.emulator.wait_idle(LOCKSTEP_WAIT)

    def shutdown(self) -> None:
        if not self._is_shutdown:
            self.emulator.stop()
        super().shutdown()
