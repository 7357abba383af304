"""The Barrett driver on the emulated WAM's bus, with the emulated world's trials.

`create_barrett_driver` is what the driver name ``barrett`` builds: the plain
`BarrettDriver` for a CAN adapter, `EmulatedBarrettDriver` for
``can_bus="emulator"``. Only the second has `hal.simulation.SimulatedTrials`
(reset a trial, look again, the object's true pose), delegated to the world
behind the bus; the bus traffic, the units and the device code are the real
driver's, unchanged. A driver on a real bus never has them.
"""

from __future__ import annotations

from typing import Any

from grasp_hal.drivers.barrett.can_bus import PythonCanBus
from grasp_hal.drivers.barrett.config import REAL_BUS
from grasp_hal.drivers.barrett.driver import BarrettDriver
from grasp_hal.hal.driver import Lifecycle
from grasp_hal.hal.errors import ConfigurationError
from grasp_hal.hal.simulation import SimulatedTrials


class EmulatedBarrettDriver(BarrettDriver):
    """`BarrettDriver` on the emulated WAM (``can_bus`` a provider, e.g. ``"emulator"``).

    Its clock is simulated time: one control period per cycle, as the emulated
    WAM steps once a cycle, so the arm's velocity filter and the silence
    watchdog see the periods the robot lived through, however slow the machine.
    A trial restarts it at 0, as the sim driver's does.
    """

    def __init__(self, **config: Any) -> None:
        self._sim_t = 0.0
        super().__init__(clock=self._simulated_time, **config)
        if self.config.can_bus == REAL_BUS:
            raise ConfigurationError(
                "barrett driver: the emulated driver needs can_bus='emulator'; on a CAN adapter "
                "use BarrettDriver (the driver name 'barrett' chooses)"
            )
        self._world: SimulatedTrials | None = None

    def _simulated_time(self) -> float:
        return self._sim_t

    def _on_configure(self) -> None:
        super()._on_configure()
        bus = self.bus
        world = getattr(bus.raw, "world", None) if isinstance(bus, PythonCanBus) else None
        if not isinstance(world, SimulatedTrials):
            self._on_shutdown()
            raise ConfigurationError(
                f"barrett driver: bus {self.config.can_bus!r} has no simulated world with trials"
            )
        self._world = world

    def cycle(self) -> None:
        self._sim_t += self.control_period
        super().cycle()

    # ------------------------------------------------------ SimulatedTrials

    def reset_trial(self, **trial: Any) -> dict[str, Any]:
        """A trial in the emulated world, then the devices restarted as at configure.

        The world is reset first (a refused trial changes nothing); it leaves the
        WAM IDLE with every puck's command dropped, so the driver goes INACTIVE
        without its deactivation writes (they would move the hand back to where
        the previous trial left it). Then the devices start afresh: a new
        velocity filter and hand state, a tare, the poll schedule from cycle 0
        and the clock from 0, so a trial does not depend on the ones before it.
        """
        world = self._require_world()
        pucks = self._require_configured("reset_trial")
        out = world.reset_trial(**trial)
        self._lifecycle = Lifecycle.INACTIVE
        self.fault = ""
        pucks.discard_late()
        self._start_devices(pucks)
        return out

    def perceive(self) -> dict[str, Any]:
        return self._require_world().perceive()

    def object_pose(self) -> tuple[Any, Any]:
        return self._require_world().object_pose()

    def trial_truth(self) -> dict[str, Any]:
        return self._require_world().trial_truth()

    def _require_world(self) -> SimulatedTrials:
        if self._world is None:
            raise ConfigurationError(
                f"barrett driver: no emulated world (driver {self.lifecycle.value}; configure it first)"
            )
        return self._world


def create_barrett_driver(**config: Any) -> BarrettDriver:
    """The Barrett driver for `config`: on the emulator's bus the one with its trials."""
    if config.get("can_bus", REAL_BUS) != REAL_BUS:
        return EmulatedBarrettDriver(**config)
    return BarrettDriver(**config)
