"""The driver node's loop configuration: `CoreConfig` (what `DriverCore` runs with) and
`CoreSettings` (what a stack sets of it), the clocks and the default watchdog."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from grasp_hal.runtime.latency import latency_ticks
from grasp_hal.runtime.safety import SafetyLimits
from grasp_hal.runtime.settings import check_settings, setting

CLOCKS = ("realtime", "lockstep")
#: The watchdog at the WAM's 500 Hz, with the controller at the same rate [s]: five
#: periods, twice the worst state -> command latency `grasp-hal bench loop` measures.
WATCHDOG = 0.010
#: On the realtime clock, how long an arm waits for its first command [s]: until it
#: comes nothing is commanded (the HAL driver's own hold, or the hold servo, holds the
#: arm), and a controller's first step of a goal may take tens of milliseconds.
FIRST_COMMAND_TIMEOUT = 0.5


def state_every(controller_rate: float | None, period: float) -> int:
    """Driver periods between two states for a controller at `controller_rate` [Hz]
    (None: every period); ValueError unless the rate divides the driver's."""
    if controller_rate is None:
        return 1
    n = 1.0 / (controller_rate * period)
    if abs(n - round(n)) > 1e-6 or round(n) < 1:
        raise ValueError(
            f"controller_rate: {controller_rate:g} Hz, expected the driver's {1 / period:g} Hz divided by a "
            f"whole number (e.g. {1 / period:g}, {1 / (2 * period):g}, {1 / (5 * period):g})"
        )
    return int(round(n))


def default_watchdog(control_period: float, state_every: int) -> float:
    """The watchdog [s] for a controller answering every `state_every`-th period: `WATCHDOG`
    plus the periods the controller's slower rate adds between two commands."""
    return WATCHDOG + (state_every - 1) * control_period


@dataclass(frozen=True)
class CoreConfig:
    """Config of the driver's lifecycle and enforcement.

    Attributes:
        clock: ``realtime`` (watchdog in wall time) or ``lockstep`` (in ticks).
        control_period: one tick [s].
        watchdog: longest time without a fresh command while ACTIVE [s].
        limits: what is enforced whatever the controller sends.
        command_latency: simulated latency [s]: the command answering the state of
            time t acts from t + command_latency on, in whole periods (rounded up);
            0 for a real robot, whose latency is real.
        latency_jitter: probability that a command acts one period later still.
        state_every: a state is published every this many periods (the controller's
            period in driver periods); between two commands the joint servo, or the
            refreshed damping of a torque command, carries the arm.
        servo_extrapolation: longest time the joint servo carries a reference forward
            [s]; None: the controller's period plus the latency plus one period, so a
            command one period late is still bridged.
        hold_servo: in HOLD the arm stays in torque mode: the joint servo holds the
            posture latched on entering it (the robot model's gravity, the WAM's hold
            stiffness within the limits, critical damping), so re-arming needs no one at the
            pendant; False: the HAL driver's own hold (the sim's brake, the WAM's
            safety module to IDLE). ESTOP and FAULT always use the HAL driver's.
    """

    clock: str = "realtime"
    control_period: float = 0.002
    watchdog: float = WATCHDOG
    limits: SafetyLimits = field(default_factory=SafetyLimits)
    command_latency: float = 0.0
    latency_jitter: float = 0.0
    state_every: int = 1
    servo_extrapolation: float | None = None
    hold_servo: bool = True

    def __post_init__(self) -> None:
        if self.clock not in CLOCKS:
            raise ValueError(f"clock: {self.clock!r} is not one of {list(CLOCKS)}")
        for name in ("control_period", "watchdog"):
            v = getattr(self, name)
            if (
                isinstance(v, bool)
                or not isinstance(v, (int, float))
                or not math.isfinite(v)
                or v <= 0
            ):
                raise ValueError(f"{name}: expected a positive number of seconds, got {v!r}")
        lat, jit = self.command_latency, self.latency_jitter
        if isinstance(lat, bool) or not isinstance(lat, (int, float)) or not math.isfinite(lat) or lat < 0:
            raise ValueError(f"command_latency: expected a number of seconds >= 0, got {lat!r}")
        n = self.state_every
        if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= 100:
            raise ValueError(f"state_every: expected a whole number of periods in 1..100, got {n!r}")
        # the watchdog must outlast a late command: the controller's period, the latency and
        # a jittered period
        most = (self.watchdog_ticks - n - 1) * self.control_period
        if self.latency_ticks * self.control_period > most + 1e-12:
            raise ValueError(
                f"command_latency: {lat} s, expected at most {max(most, 0.0):g} s (the watchdog "
                f"{self.watchdog:g} s less the controller's period, {n} period(s), and one period)"
            )
        ex = self.servo_extrapolation
        if ex is not None and (isinstance(ex, bool) or not isinstance(ex, (int, float))
                               or not math.isfinite(ex) or not 0 <= ex <= self.watchdog):
            raise ValueError(
                f"servo_extrapolation: expected seconds in [0, the watchdog {self.watchdog:g}], got {ex!r}")
        if isinstance(jit, bool) or not isinstance(jit, (int, float)) or not 0.0 <= jit < 1.0:
            raise ValueError(f"latency_jitter: expected a probability in [0, 1), got {jit!r}")

    @property
    def latency_ticks(self) -> int:
        return latency_ticks(self.command_latency, self.control_period)

    @property
    def watchdog_ticks(self) -> int:
        return max(1, round(self.watchdog / self.control_period))

    @property
    def extrapolation(self) -> float:
        """The joint servo's longest extrapolation [s] (`servo_extrapolation` or its default)."""
        if self.servo_extrapolation is not None:
            return float(self.servo_extrapolation)
        return (self.state_every + self.latency_ticks + 1) * self.control_period


@dataclass(frozen=True)
class CoreSettings:
    """What a stack sets of the driver's loop (``driver.core``), in SI units; `core_config`
    resolves it, with the driver's period, into a `CoreConfig`."""

    clock: str = setting("realtime", choices=CLOCKS,
                         doc="realtime (wall-clock ticks) or lockstep (each tick waits for its command)")
    watchdog: float | None = setting(None, 0.002, 1.0, "seconds",
                                     "longest time without a fresh command while ACTIVE; null: `default_watchdog`")
    command_latency: float | None = setting(None, 0.0, 1.0, "seconds",
                                            "simulated command latency; null: one period for a simulated driver, "
                                            "none for a real one (its latency is real)")
    latency_jitter: float = setting(0.0, 0.0, 0.99, "a probability",
                                    "probability that a simulated command acts one period later still")
    controller_rate: float | None = setting(None, 1.0, 10_000.0, "Hz",
                                            "the controller's rate, the driver's divided by a whole number; "
                                            "null: the driver's")
    hold_servo: bool = setting(True, doc="HOLD by the joint servo (`CoreConfig.hold_servo`)")
    lockstep_wait: float = setting(2.0, 0.001, 60.0, "seconds",
                                   "lockstep: longest wait for the command answering a state")
    lockstep_resend: float = setting(0.05, 0.001, 60.0, "seconds",
                                     "lockstep: re-publish the state after this long without its command")

    def __post_init__(self) -> None:
        check_settings(self)

    def core_config(self, control_period: float, limits: SafetyLimits, command_latency: float,
                    latency_jitter: float) -> CoreConfig:
        """The core's config at the driver's `control_period` with the resolved latency.

        Raises:
            ValueError: a rate or latency this period or watchdog does not allow.
        """
        every = state_every(self.controller_rate, control_period)
        watchdog = default_watchdog(control_period, every) if self.watchdog is None else float(self.watchdog)
        return CoreConfig(clock=self.clock, control_period=control_period, watchdog=watchdog, limits=limits,
                          command_latency=command_latency, latency_jitter=latency_jitter, state_every=every,
                          hold_servo=self.hold_servo)
