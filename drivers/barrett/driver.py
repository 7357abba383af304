"""`BarrettDriver`: the real WAM 7-DOF + BH8-280 + wrist F/T over one CAN bus.

Lifecycle (hal.driver): ``configure()`` opens the bus, checks the safety module
(node 10), wakes the pucks, reads their CTS/IPNM, checks the WAM is zeroed,
builds the devices and reads every sensor once. ``activate()`` resets the
commands to the measured state (zero arm torque, hand holding where it is).
``cycle()`` is one bus cycle: the arm's torques (two packed group messages),
a few queued hand writes, the position and F/T requests, and one slot of the
slower polls (hand P, SG, MODE and the safety module's MODE, in turn).

The safety module: software may E-stop and may go ACTIVE -> IDLE, but only a
person at the pendant moves ESTOP -> IDLE and IDLE -> ACTIVE. So ``configure``
and ``activate`` refuse an E-stopped WAM with `SafetyInterlockError`, and
``activate`` is allowed while the module is IDLE: the controller's torques are
then already streaming when the person presses Shift+Activate, as in
libbarrett's examples (start gravity compensation, then activate), instead of
the arm falling until the first command arrives. ``safety_mode`` tells which.

Not thread-safe: configure, cycle and the devices' commands belong to one thread.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from typing import Any

from grasp_hal.drivers.barrett import conversions as cv
from grasp_hal.drivers.barrett import protocol as pr
from grasp_hal.drivers.barrett.arm import BarrettArm
from grasp_hal.drivers.barrett.can_bus import CanBus, open_bus, open_provider
from grasp_hal.drivers.barrett.config import REAL_BUS, BarrettConfig
from grasp_hal.drivers.barrett.errors import BusTimeoutError, SafetyInterlockError
from grasp_hal.drivers.barrett.hand import BarrettHand
from grasp_hal.drivers.barrett.pucks import PuckBus, Replies, ReplyKey, position_key, prop_key
from grasp_hal.drivers.barrett.safety import SafetyMode, check_software_request
from grasp_hal.drivers.barrett.sensors import BarrettForceTorque, BarrettStrain
from grasp_hal.hal.driver import Driver, Lifecycle
from grasp_hal.hal.errors import ConfigurationError, HalError, MessageError, NotActiveError

log = logging.getLogger(__name__)

_HAND_NAMES = dict(zip(pr.HAND_NODES, ("F1", "F2", "F3", "SPREAD"), strict=True))
_MOTOR_NODES = pr.ARM_NODES + pr.HAND_NODES
_F = ReplyKey("F", pr.FT_NODE)
_T = ReplyKey("T", pr.FT_NODE)
_A = ReplyKey("A", pr.FT_NODE)
_SAFETY_MODE = prop_key(pr.SAFETY_NODE, pr.SafetyProp.MODE)
#: Log the first this many frames that do not decode, then one line per LOG_EVERY.
LOG_FIRST = 10
LOG_EVERY = 1000


def describe_node(node: int) -> str:
    """A person's name for a CAN node, e.g. ``arm puck J3 (CAN node 3)``."""
    if node in pr.ARM_NODES:
        return f"arm puck J{node} (CAN node {node})"
    if node in _HAND_NAMES:
        return f"hand puck {_HAND_NAMES[node]} (CAN node {node})"
    if node == pr.FT_NODE:
        return f"F/T sensor (CAN node {node})"
    if node == pr.SAFETY_NODE:
        return f"safety module (CAN node {node})"
    return f"CAN node {node}"


class BarrettDriver(Driver):
    """The Barrett WAM, BH8-280 and F/T sensor behind the HAL.

    Args:
        bus: a `CanBus` to use instead of opening the configured one (tests, or
            a bus the caller opened); the driver closes it on shutdown.
        clock: the driver's clock [s] (``time.monotonic``).
        sleep: how the driver waits while pucks wake (``time.sleep``).
        **config: see `BarrettConfig` (``can_backend="socketcan"``,
            ``can_interface="can0"``, ``can_bus="emulator"``, ``control_period=0.002``,
            ...); unknown keys are errors.

    Raises:
        ConfigurationError: a config key is unknown or a value is invalid.
    """

    arm: BarrettArm
    hand: BarrettHand
    ft: BarrettForceTorque
    strain: BarrettStrain

    def __init__(
        self,
        *,
        bus: CanBus | None = None,
        clock: Callable[[], float] | None = None,
        sleep: Callable[[float], None] | None = None,
        **config: Any,
    ) -> None:
        super().__init__()
        if bus is not None and not isinstance(bus, CanBus):
            raise ConfigurationError(
                f"barrett driver: bus={bus!r} is not a CanBus; to choose a bus by name use "
                f"can_bus='emulator' or can_backend/can_interface"
            )
        self.config = BarrettConfig.from_kwargs(config)
        self.control_period = self.config.control_period
        self._given_bus = bus
        self._clock = clock or time.monotonic
        self._sleep = sleep or time.sleep
        self._pucks: PuckBus | None = None
        self._t0 = 0.0
        self._cycle = 0
        self._last_heard: dict[int, float] = {}
        self._allowed_silence: dict[int, float] = {}
        #: The safety module's last known mode (polled every `safety_period`).
        self.safety_mode: SafetyMode | None = None
        #: Why the driver last left ACTIVE on its own ("" if it did not).
        self.fault = ""
        #: VERS, ROLE, CTS, IPNM of each motor puck, read at configure.
        self.puck_info: dict[int, dict[str, int]] = {}
        #: Replies that arrived but did not make sense (bad strain values, modes).
        self.bad_values = 0

    @property
    def bus(self) -> CanBus | None:
        """The bus the driver talks on (None before configure and after shutdown)."""
        return self._pucks.bus if self._pucks is not None else None

    # ------------------------------------------------------------ clock

    def time(self) -> float:
        return self._clock() - self._t0 if self._pucks is not None else 0.0

    # -------------------------------------------------------- lifecycle

    def _on_configure(self) -> None:
        cfg = self.config
        bus = self._given_bus
        if bus is None and cfg.can_bus != REAL_BUS:
            # the emulated WAM runs at the driver's period: one step per cycle
            options = {"control_period": cfg.control_period, **(cfg.can_bus_options or {})}
            bus = open_provider(cfg.can_bus, **options)
        elif bus is None:
            try:
                bus = open_bus(cfg.can_backend, cfg.can_interface)
            except ConfigurationError as e:
                if cfg.can_interface_source == "default":
                    raise
                raise ConfigurationError(
                    f"{e} (the name came from {cfg.can_interface_source})"
                ) from e
        try:
            self._configure_on(PuckBus(bus))
        except BaseException:
            self._pucks = None
            if self._given_bus is None:
                bus.close()
            raise

    def _configure_on(self, pucks: PuckBus) -> None:
        cfg = self.config
        timeout = cfg.configure_timeout
        self._check_safety_module(pucks)
        woken = pucks.wake(
            (*pr.ARM_NODES, pr.FT_NODE, *pr.HAND_NODES),
            timeout,
            cfg.wake_up_time,
            describe_node,
            self._sleep,
        )
        if woken:
            log.info("woke %s", ", ".join(describe_node(n) for n in woken))
        info = self._read_motor_pucks(pucks)
        self._zero_if_needed(pucks, [info[n]["CTS"] for n in pr.ARM_NODES])
        if cfg.hand_tstop_ms is not None:
            for n in pr.HAND_NODES:
                pucks.send_set(n, pr.MotorProp.TSTOP, cfg.hand_tstop_ms)
        self.puck_info = info
        self._pucks = pucks
        self._start_devices(pucks)

    def _start_devices(self, pucks: PuckBus) -> None:
        """The devices built from the pucks' CTS/IPNM, tared, the clock and the poll
        schedule started, every sensor read once (the end of configure)."""
        info = self.puck_info
        self.arm = BarrettArm(
            self, [info[n]["CTS"] for n in pr.ARM_NODES], [info[n]["IPNM"] for n in pr.ARM_NODES]
        )
        self.hand = BarrettHand(
            self, [info[n]["CTS"] for n in pr.HAND_NODES], [info[n]["IPNM"] for n in pr.HAND_NODES]
        )
        self.ft = BarrettForceTorque(self._send_tare)
        self.strain = BarrettStrain()
        if self.config.tare_on_configure:
            self.ft.tare()
        self._t0 = self._clock()
        self._cycle = 0
        self._poll_everything(pucks)

    def _on_activate(self) -> None:
        mode = self._read_safety_mode()
        self.safety_mode = mode
        if mode is SafetyMode.ESTOP:
            raise SafetyInterlockError(
                "barrett driver: cannot activate, the safety module (CAN node 10) is in "
                "ESTOP and software may not move it ESTOP -> IDLE; a person must release "
                "the E-stop and press Shift+Idle on the pendant, then activate again"
            )
        if mode is SafetyMode.IDLE:
            log.info(
                "safety module IDLE: torques stream but act only once a person presses "
                "Shift+Activate on the pendant (software may not move IDLE -> ACTIVE)"
            )
        self.fault = ""
        self.arm.reset()
        self.hand.hold()

    def _on_deactivate(self) -> None:
        # Called from deactivate() and shutdown(), and by the driver itself on an
        # E-stop or a silent bus: never raise, or the lifecycle would stay ACTIVE.
        self.arm.reset()
        self.hand.hold()
        pucks = self._pucks
        if pucks is None:
            return
        try:
            self._send_arm_torques(pucks)
            for node, prop, value in self.hand.pop_writes():
                pucks.send_set(node, prop, value)
            if self.safety_mode is not SafetyMode.ESTOP:
                mode = pucks.get(pr.SAFETY_NODE, pr.SafetyProp.MODE, self.config.configure_timeout)
                if mode == SafetyMode.ACTIVE:
                    # ACTIVE -> IDLE is the one move software may make besides
                    # E-stop; in IDLE the windings are shorted and the arm settles.
                    pucks.send_set(pr.SAFETY_NODE, pr.SafetyProp.MODE, SafetyMode.IDLE)
        except HalError as e:
            self.fault = self.fault or f"deactivate: {e}"
            log.error("barrett driver: deactivate could not reach the pucks: %s", e)

    def _on_shutdown(self) -> None:
        pucks, self._pucks = self._pucks, None
        if pucks is not None:
            pucks.bus.close()
        elif self._given_bus is not None:
            self._given_bus.close()

    # ------------------------------------------------------------ cycle

    def cycle(self) -> None:
        """One bus cycle: send the pending commands, then read replies.

        Raises:
            NotActiveError: the driver is not configured.
            BusTimeoutError: pucks have been silent longer than ``max_silence``
                (the driver deactivates itself first).
            CanBusError: the bus refused a frame.
        """
        pucks = self._require_configured("cycle")
        cfg = self.config
        k, self._cycle = self._cycle, self._cycle + 1
        slots = self._slots(k)
        pucks.discard_late()
        if self.lifecycle is Lifecycle.ACTIVE:
            self._send_arm_torques(pucks)
            if not {"hand_p", "hand_sg", "hand_mode"} & set(slots):
                # Only in cycles without a hand poll: the bus time of one cycle
                # (1 Mbit/s, ~0.1 ms a frame) has room for one or the other.
                for node, prop, value in self.hand.pop_writes(cfg.max_hand_writes_per_cycle):
                    pucks.send_set(node, prop, value)
        expected = self._send_requests(pucks, *slots)
        replies = pucks.collect(expected, cfg.reply_timeout)
        if replies.bad_frames:
            self._log_bad_frames(pucks, replies.bad_frames)
        now = self.time()
        self._absorb(replies, now)
        self._check_silence(now)

    def diagnostics(self) -> dict[str, Any]:
        """The bus's counters: frames that did not decode (``bad_frames``), replies
        nobody waited for (``stray_frames``), replies whose values made no sense
        (``bad_values``), and the safety module's last mode."""
        pucks = self._pucks
        return {
            "bus": pucks.name if pucks is not None else None,
            "cycles": self._cycle,
            "bad_frames": pucks.bad_frames if pucks is not None else 0,
            "stray_frames": pucks.stray_frames if pucks is not None else 0,
            "bad_values": self.bad_values,
            "safety_mode": getattr(self.safety_mode, "name", None),
            "fault": self.fault,
        }

    def _log_bad_frames(self, pucks: PuckBus, new: int) -> None:
        total = pucks.bad_frames
        # the first few, then one line per LOG_EVERY: a noisy bus must not flood the log
        if total - new < LOG_FIRST or total // LOG_EVERY > (total - new) // LOG_EVERY:
            log.warning(
                "barrett driver: %d frame(s) on %s did not decode (%d so far); dropped, the "
                "cycle goes on with the replies that did", new, pucks.name, total,
            )

    def set_safety_mode(self, mode: SafetyMode) -> None:
        """Ask the safety module for `mode`: ESTOP always, ACTIVE -> IDLE; nothing else.

        Raises:
            SafetyInterlockError: ESTOP -> IDLE/ACTIVE or IDLE -> ACTIVE, a person's move.
            BusTimeoutError: the safety module does not answer.
        """
        pucks = self._require_configured("set_safety_mode")
        mode = SafetyMode(mode)
        if mode is SafetyMode.ESTOP:
            # E-stop first, questions later: no read before sending.
            pucks.send_set(pr.SAFETY_NODE, pr.SafetyProp.MODE, SafetyMode.ESTOP)
            self.safety_mode = SafetyMode.ESTOP
            if self.lifecycle is Lifecycle.ACTIVE:
                self.fault = "software E-stop"
                self.deactivate()
            return
        current = self._read_safety_mode(error=BusTimeoutError)
        check_software_request(current, mode)
        if mode is not current:
            pucks.send_set(pr.SAFETY_NODE, pr.SafetyProp.MODE, mode)

    # -------------------------------------------------------- internals

    def _require_configured(self, what: str) -> PuckBus:
        if self._pucks is None or self.lifecycle not in (Lifecycle.INACTIVE, Lifecycle.ACTIVE):
            raise NotActiveError(f"{what}: driver is {self.lifecycle.value}; configure it first")
        return self._pucks

    def _read_safety_mode(self, error: type[HalError] = ConfigurationError) -> SafetyMode:
        assert self._pucks is not None
        timeout = self.config.configure_timeout
        mode = self._pucks.get(pr.SAFETY_NODE, pr.SafetyProp.MODE, timeout)
        if mode is None:
            raise error(
                f"barrett driver: the safety module (CAN node 10) did not answer on "
                f"{self._pucks.name} within {timeout * 1000:g} ms"
            )
        return _safety_mode(mode, error)

    def _check_safety_module(self, pucks: PuckBus) -> None:
        timeout = self.config.configure_timeout
        vers = pucks.get(pr.SAFETY_NODE, pr.SafetyProp.VERS, timeout)
        mode = pucks.get(pr.SAFETY_NODE, pr.SafetyProp.MODE, timeout)
        if vers is None or mode is None:
            raise ConfigurationError(
                f"barrett driver: the safety module (CAN node 10) did not answer on "
                f"{pucks.name} within {timeout * 1000:g} ms; is the WAM powered on, and "
                f"is {pucks.name} the WAM's bus (driver config `can_interface`)?"
            )
        if vers < pr.MIN_SAFETY_FIRMWARE:
            raise ConfigurationError(
                f"barrett driver: safety module (CAN node 10) firmware VERS={vers}; this "
                f"driver's property ids need VERS >= {pr.MIN_SAFETY_FIRMWARE}"
            )
        self.safety_mode = _safety_mode(mode, ConfigurationError)
        if self.safety_mode is SafetyMode.ESTOP:
            raise SafetyInterlockError(
                "barrett driver: the safety module (CAN node 10) is in ESTOP; software may "
                "not move it ESTOP -> IDLE: a person must release the E-stop and press "
                "Shift+Idle on the pendant, then configure again"
            )

    def _read_motor_pucks(self, pucks: PuckBus) -> dict[int, dict[str, int]]:
        timeout = self.config.configure_timeout
        props = {"VERS": pr.MotorProp.VERS, "ROLE": pr.MotorProp.ROLE}
        info: dict[int, dict[str, int]] = {n: {} for n in _MOTOR_NODES}
        for name, prop in props.items():
            for n, v in pucks.require(_MOTOR_NODES, prop, timeout, describe_node).items():
                info[n][name] = v
        for n in _MOTOR_NODES:
            vers, role = info[n]["VERS"], info[n]["ROLE"]
            if vers < pr.MIN_MOTOR_FIRMWARE:
                raise ConfigurationError(
                    f"barrett driver: {describe_node(n)} firmware VERS={vers}; this driver's "
                    f"property ids need VERS >= {pr.MIN_MOTOR_FIRMWARE}"
                )
            want = (pr.ROLE_BHAND,) if n in pr.HAND_NODES else (pr.ROLE_TATER, pr.ROLE_WRAPTOR)
            if role & pr.ROLE_MASK not in want:
                raise ConfigurationError(
                    f"barrett driver: {describe_node(n)} has ROLE={role:#x} (role "
                    f"{role & pr.ROLE_MASK}); expected role {' or '.join(map(str, want))}"
                )
            if n in pr.HAND_NODES[:3] and not role & pr.RO_STRAIN:
                raise ConfigurationError(
                    f"barrett driver: {describe_node(n)} reports no fingertip strain gauge "
                    f"(ROLE={role:#x} lacks RO_Strain {pr.RO_STRAIN:#x}); the driver needs "
                    f"all three for `strain`"
                )
        for name, prop in (("CTS", pr.MotorProp.CTS), ("IPNM", pr.MotorProp.IPNM)):
            for n, v in pucks.require(_MOTOR_NODES, prop, timeout, describe_node).items():
                if v <= 0:
                    raise ConfigurationError(
                        f"barrett driver: {describe_node(n)} reports {name}={v}; expected > 0"
                    )
                info[n][name] = v
        return info

    def _zero_if_needed(self, pucks: PuckBus, cts: list[int]) -> None:
        cfg = self.config
        zero = pucks.require(
            [pr.SAFETY_NODE], pr.SafetyProp.ZERO, cfg.configure_timeout, describe_node
        )[pr.SAFETY_NODE]
        if zero == 1:
            return
        if not cfg.zero_at_home:
            raise ConfigurationError(
                f"barrett driver: the WAM is not zeroed (safety module ZERO={zero}), so its "
                f"joint angles are unknown. Put the arm in its home posture {cfg.home} rad "
                f"and configure with zero_at_home=True (only when it really is there)"
            )
        # LowLevelWam::definePosition: let the safety module ignore the velocity
        # faults the jump in position causes, set each puck's P, mark zeroed.
        pucks.send_set(pr.SAFETY_NODE, pr.SafetyProp.IFAULT, 8)
        counts = cv.joint_positions_to_motor_counts(cfg.home, cts)
        for n, c in zip(pr.ARM_NODES, counts, strict=True):
            pucks.send_set(n, pr.MotorProp.P, math.floor(c))
            self._sleep(0.001)
        pucks.send_set(pr.SAFETY_NODE, pr.SafetyProp.ZERO, 1)
        log.info("WAM zeroed at home %s", cfg.home)

    def _send_tare(self) -> None:
        # Not _require_configured: configure() tares before the lifecycle says so.
        if self._pucks is None:
            raise NotActiveError(f"ft.tare: driver is {self.lifecycle.value}; configure it first")
        self._pucks.send_set(pr.FT_NODE, pr.FtProp.FT, 0)

    def _send_arm_torques(self, pucks: PuckBus) -> None:
        pt = self.arm.puck_torques
        n = pr.PUCKS_PER_TORQUE_GROUP
        pucks.send_packed_torques(pr.Group.LOWER_WAM, pr.MotorProp.T, pt[:n])
        pucks.send_packed_torques(pr.Group.UPPER_WAM, pr.MotorProp.T, pt[n:])

    def _slots(self, k: int) -> tuple[str, ...]:
        """The slow polls cycle `k` carries, spread so that no cycle overruns the bus.

        Every cycle: 2 torque frames, 2 requests, 9 replies (~1.2 ms at 1 Mbit/s).
        A hand poll adds 1 request and 4 replies; slot 3 carries the safety
        module's MODE and the accelerometer, and the hand's writes.
        """
        cfg = self.config
        slot = k % cfg.hand_every
        if slot < 3:
            return (("hand_p", "hand_sg", "hand_mode")[slot],)
        if slot > 3:
            return ()
        out: tuple[str, ...] = ("accel",) if cfg.ft_accel else ()
        if (k // cfg.hand_every) % cfg.safety_every == 0:
            out += ("safety",)
        return out

    def _send_requests(self, pucks: PuckBus, *slots: str) -> list[ReplyKey]:
        pucks.send_get(pr.Group.WAM, pr.MotorProp.P)
        pucks.send_get(pr.FT_NODE, pr.FtProp.FT)
        expected = [position_key(n) for n in pr.ARM_NODES] + [_F, _T]
        for slot in slots:
            if slot == "hand_p":
                pucks.send_get(pr.Group.HAND, pr.MotorProp.P)
                expected += [position_key(n) for n in pr.HAND_NODES]
            elif slot == "accel":
                pucks.send_get(pr.FT_NODE, pr.FtProp.A)
                expected.append(_A)
            elif slot == "hand_sg":
                pucks.send_get(pr.Group.HAND, pr.MotorProp.SG)
                expected += [prop_key(n, pr.MotorProp.SG) for n in pr.HAND_NODES]
            elif slot == "hand_mode":
                pucks.send_get(pr.Group.HAND, pr.MotorProp.MODE)
                expected += [prop_key(n, pr.MotorProp.MODE) for n in pr.HAND_NODES]
            elif slot == "safety":
                pucks.send_get(pr.SAFETY_NODE, pr.SafetyProp.MODE)
                expected.append(_SAFETY_MODE)
        return expected

    def _poll_everything(self, pucks: PuckBus) -> None:
        """Read every sensor once (end of configure), so read() works at once."""
        slots = ["hand_p", "hand_sg", "hand_mode", "safety"] + ["accel"] * self.config.ft_accel
        expected = self._send_requests(pucks, *slots)
        replies = pucks.collect(expected, self.config.configure_timeout)
        silent = sorted({k.node for k in replies.missing})
        if silent:
            raise ConfigurationError(
                f"barrett driver: {', '.join(describe_node(n) for n in silent)} did not "
                f"answer the first sensor poll on {pucks.name}; check the CAN cabling"
            )
        now = self.time()
        self._absorb(replies, now)
        every = self.config.hand_every * self.control_period
        self._allowed_silence = {n: self.control_period for n in (*pr.ARM_NODES, pr.FT_NODE)}
        self._allowed_silence.update({n: every for n in pr.HAND_NODES})
        self._allowed_silence[pr.SAFETY_NODE] = every * self.config.safety_every
        self._last_heard = {n: now for n in self._allowed_silence}

    def _absorb(self, replies: Replies, now: float) -> None:
        v = replies.values
        for key in v:
            self._last_heard[key.node] = now
        arm = [v.get(position_key(n)) for n in pr.ARM_NODES]
        if all(p is not None for p in arm):
            self.arm.update_positions([p[0] for p in arm], now)  # type: ignore[index]
        force, torque = v.get(_F), v.get(_T)
        if force is not None or torque is not None:
            self.ft.update(
                force[0] if force else None,
                torque[0] if torque else None,
                [force[1] if force else None, torque[1] if torque else None],
            )
        if _A in v:
            self.ft.update_accel(v[_A][0])
        hand = [v.get(position_key(n)) for n in pr.HAND_NODES]
        if all(p is not None for p in hand):
            self.hand.update_positions(
                [p[0] for p in hand],  # type: ignore[index]
                [p[1] for p in hand],  # type: ignore[index]
            )
        sg = [v.get(prop_key(n, pr.MotorProp.SG)) for n in pr.HAND_NODES[:3]]
        if all(s is not None for s in sg):
            try:
                self.strain.update([int(s) for s in sg if s is not None])
            except MessageError as e:
                self.bad_values += 1
                log.warning("barrett driver: %s (keeping the last strain reading)", e)
        modes_key = [prop_key(n, pr.MotorProp.MODE) for n in pr.HAND_NODES]
        if any(k in v for k in modes_key):
            self.hand.update_modes([v.get(k) for k in modes_key])
        if _SAFETY_MODE in v:
            try:
                self._on_safety_mode(_safety_mode(v[_SAFETY_MODE]))
            except MessageError as e:
                self.bad_values += 1
                log.warning("barrett driver: %s", e)

    def _on_safety_mode(self, mode: SafetyMode) -> None:
        if mode is not self.safety_mode:
            log.info("safety module: %s -> %s", getattr(self.safety_mode, "name", None), mode.name)
        self.safety_mode = mode
        if mode is SafetyMode.ESTOP and self.lifecycle is Lifecycle.ACTIVE:
            self.fault = "the safety module reported ESTOP"
            log.error("barrett driver: E-stop; deactivating")
            self.deactivate()

    def _check_silence(self, now: float) -> None:
        limit = self.config.max_silence
        silent = [
            n
            for n, period in self._allowed_silence.items()
            if now - self._last_heard.get(n, now) > limit + period
        ]
        if not silent:
            return
        assert self._pucks is not None
        worst = max(now - self._last_heard[n] for n in silent)
        msg = (
            f"barrett driver: {', '.join(describe_node(n) for n in silent)} silent on "
            f"{self._pucks.name} for up to {worst * 1000:.0f} ms (max_silence "
            f"{limit * 1000:g} ms); check the CAN cable and the WAM's power"
        )
        if self.lifecycle is Lifecycle.ACTIVE:
            self.fault = msg
            self.deactivate()
        raise BusTimeoutError(msg)


def _safety_mode(value: int, error: type[HalError] = MessageError) -> SafetyMode:
    try:
        return SafetyMode(value)
    except ValueError:
        raise error(
            f"barrett driver: safety module (CAN node 10) reports MODE={value}; expected "
            f"0 (ESTOP), 1 (IDLE) or 2 (ACTIVE)"
        ) from None
