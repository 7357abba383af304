"""`WamEmulator`: the WAM's CAN nodes on a python-can bus, backed by the MuJoCo sim.

It answers what the real robot answers, in its units: arm pucks 1-7 (encoder
counts, torques in puck units), the F/T sensor 8 (raw int16 counts, self-tare),
the safety module 10 (modes; only the pendant methods move it up), hand pucks
11-14 (encoders, strain gauges, moves). Physics: one `SimDriver`, stepped one
control period for every position request to the WAM group, which a driver
sends once a cycle, so the emulated arm runs in lockstep with the driver
however slow the machine. While the safety module is not ACTIVE the pucks
take no torque and the sim holds the arm where it is (its brake model).

Frames it does not understand are counted (`stats`) and logged, never raised;
requests a real node would ignore are counted as refused and not answered.
"""

from __future__ import annotations

import logging
import sys
import threading
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import can
import numpy as np

from grasp_hal.drivers.barrett import protocol as pr
from grasp_hal.hal.arm import ArmCommand
from grasp_hal.hal.driver import Lifecycle
from grasp_hal.hal.errors import ConfigurationError
from grasp_hal.sim_driver.driver import SimDriver
from grasp_hal.sim_driver.wam_emulator import units
from grasp_hal.sim_driver.wam_emulator.ft import accel_reading, ft_reading, tare_offset
from grasp_hal.sim_driver.wam_emulator.hand import HandPucks
from grasp_hal.sim_driver.wam_emulator.pucks import (
    ForceTorquePuck,
    MotorPuck,
    Refused,
    SafetyMode,
    SafetyModule,
)
from grasp_hal.sim_driver.wam_emulator.virtual import CountingVirtualBus

log = logging.getLogger(__name__)
M = pr.MotorProp

GROUPS: dict[int, tuple[int, ...]] = {
    pr.Group.WHOLE_BUS: (*pr.ARM_NODES, pr.FT_NODE, *pr.HAND_NODES),  # not the safety module
    pr.Group.LOWER_WAM: pr.ARM_NODES[:4],
    pr.Group.UPPER_WAM: pr.ARM_NODES[4:],
    pr.Group.WAM: pr.ARM_NODES,
    pr.Group.HAND: pr.HAND_NODES,
}
NODES = frozenset((*pr.ARM_NODES, pr.FT_NODE, pr.SAFETY_NODE, *pr.HAND_NODES))
#: Log the first this many problems of each kind, then every LOG_EVERY-th.
LOG_FIRST = 10
LOG_EVERY = 1000
#: GIL hand-over interval [s] while an emulator runs: CPython's default 5 ms would let
#: the driver's thread keep the GIL past its 1.5 ms reply timeout (as services.driver_node).
SWITCH_INTERVAL = 0.0005
#: Cycles the sim runs before the bus is served: a powered robot has stood a while,
#: and its F/T history (which a tare averages) is full of real readings.
SETTLE_CYCLES = 30


@dataclass
class FrameStats:
    """What the emulator received and what it made of it."""

    received: int = 0
    replies: int = 0
    ticks: int = 0  # physics steps (position requests to the WAM group)
    ignored: int = 0  # frames from other nodes (replies), not for the pucks
    malformed: int = 0  # payloads of no request's layout
    unknown: int = 0  # not a standard data frame, or to no node or group on the bus
    refused: int = 0  # well-formed requests a real node would ignore
    errors: int = 0  # bugs of the emulator itself, caught so it goes on
    reasons: Counter[str] = field(default_factory=Counter)


class WamEmulator:
    """The emulated WAM, BH8-280 and F/T on python-can ``virtual`` channel `channel`.

    Args:
        channel: the virtual channel; the driver opens the same one.
        control_period: the driver's cycle [s]; one physics step per cycle.
        sim: keyword config of the `SimDriver` behind it (object, seed, ...).
        safety_mode: the safety module's mode at power-on ("IDLE"; "ACTIVE"
            as if a person had already pressed Shift+Activate).
        zeroed: whether the WAM's joint angles are known (safety ZERO).
        asleep: nodes that start in their monitor (STAT RESET) until woken.
        attendant: a person stands at the pendant and presses Shift+Activate
            once torques stream to an IDLE WAM (libbarrett's procedure: start
            the controller, then activate); never releases an E-stop.
        noise_every: a noisy bus, for tests: every this many physics steps one
            malformed reply reaches the driver before the real ones (a position
            of 2 bytes, a property reply of 1, an F/T triplet of 3, in turn); 0: none.

    Raises:
        ConfigurationError: a bad option; names it and what is allowed.
    """

    def __init__(
        self,
        channel: str,
        *,
        control_period: float = 0.002,
        sim: dict[str, Any] | None = None,
        safety_mode: str = "IDLE",
        zeroed: bool = True,
        asleep: tuple[int, ...] | list[int] = (),
        attendant: bool = False,
        noise_every: int = 0,
    ) -> None:
        if safety_mode not in SafetyMode.__members__:
            raise ConfigurationError(
                f"wam emulator: safety_mode={safety_mode!r} is invalid; allowed: "
                f"{list(SafetyMode.__members__)}"
            )
        bad = sorted(set(asleep) - set(pr.ARM_NODES) - set(pr.HAND_NODES))
        if bad:
            raise ConfigurationError(
                f"wam emulator: asleep={list(asleep)} is invalid ({bad}); allowed: motor "
                f"pucks {list(pr.ARM_NODES + pr.HAND_NODES)}"
            )
        if isinstance(noise_every, bool) or not isinstance(noise_every, int) or noise_every < 0:
            raise ConfigurationError(
                f"wam emulator: noise_every={noise_every!r} is invalid; allowed: an integer >= 0 (0: none)"
            )
        if not isinstance(attendant, bool):
            raise ConfigurationError(f"wam emulator: attendant={attendant!r} is invalid; allowed: true or false")
        if not isinstance(sim, (dict, type(None))):
            raise ConfigurationError(f"wam emulator: sim={sim!r} is invalid; allowed: a map")
        self.channel = channel
        self.attendant = attendant
        self.noise_every = noise_every
        #: Malformed replies sent (`noise_every`).
        self.noise_sent = 0
        self.control_period = float(control_period)
        #: Times the attendant pressed Shift+Activate.
        self.activations = 0
        self.sim = SimDriver(control_period=control_period, **(sim or {}))
        self.sim.configure()
        for _ in range(SETTLE_CYCLES):
            self.sim.cycle()
        self.safety = SafetyModule(zeroed=bool(zeroed), mode=SafetyMode[safety_mode])
        self.ft = ForceTorquePuck()
        self.pucks: dict[int, MotorPuck] = {}
        for i, n in enumerate((*pr.ARM_NODES, *pr.HAND_NODES)):
            hand = n in pr.HAND_NODES
            role = pr.ROLE_BHAND | (pr.RO_STRAIN if hand and n != 14 else 0) if hand else pr.ROLE_TATER
            # IPNMs differ a little per puck, as calibrated ones do, so a mix-up shows
            self.pucks[n] = MotorPuck(n, role, units.IPNM + 10 * i, asleep=n in asleep)
        self.hand = HandPucks(self.sim, {n: self.pucks[n] for n in pr.HAND_NODES})
        #: Arm encoder offsets [counts] after a SET of P (the WAM being zeroed).
        self.arm_offset = {n: 0 for n in pr.ARM_NODES}
        #: Latest torque [puck units] each arm puck was sent.
        self.torques = {n: 0 for n in pr.ARM_NODES}
        #: Nodes that do not answer (unplugged, or dead): for fault tests.
        self.silent: set[int] = set()
        self.stats = FrameStats()
        self._lock = threading.RLock()
        # frames answered, against the frames delivered to the bus: see `wait_idle`
        self._idle = threading.Condition()
        self._done = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._bus = CountingVirtualBus(channel)
        self._sync_safety()

    # -------------------------------------------------------- lifecycle

    def start(self) -> WamEmulator:
        """Serve the bus from a daemon thread until `stop`.

        Lowers the interpreter's GIL switch interval to `SWITCH_INTERVAL` (process-wide,
        never raised), so that replies come within the driver's reply timeout.
        """
        if sys.getswitchinterval() > SWITCH_INTERVAL:
            sys.setswitchinterval(SWITCH_INTERVAL)
        self._thread = threading.Thread(target=self._serve, name=f"wam-emulator {self.channel}", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        with self._idle:
            self._idle.notify_all()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._bus.shutdown()
        self.sim.shutdown()

    def __enter__(self) -> WamEmulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ---------------------------------------------------------- pendant

    def press_estop(self) -> None:
        with self._lock:
            self.safety.press_estop()
            self._sync_safety()

    def release_estop(self) -> None:
        with self._lock:
            self.safety.release_estop()

    def shift_idle(self) -> None:
        with self._lock:
            self.safety.shift_idle()
            self._sync_safety()

    def shift_activate(self) -> None:
        with self._lock:
            self.safety.shift_activate()
            self._sync_safety()

    # ----------------------------------------------------------- trials

    def reset_trial(self, **trial: Any) -> dict[str, Any]:
        """A new trial in the world behind the bus (`SimDriver.reset_trial`'s arguments).

        What a person does between two trials of the real robot: the WAM to IDLE
        (its pucks drop their torques), the scene set up, the arm back at the
        ready posture. Encoder zero, tare and the pucks' other properties stay.
        A refused trial (ValueError) changes nothing.
        """
        with self._lock:
            out = self.sim.reset_trial(**trial)  # checks its arguments before it changes anything
            if self.safety.mode is SafetyMode.ACTIVE:
                self.safety.mode = SafetyMode.IDLE
            self.torques = {n: 0 for n in pr.ARM_NODES}
            self._sync_safety()
            self.hand.reset()
            return out

    def perceive(self) -> dict[str, Any]:
        with self._lock:
            return self.sim.perceive()

    def object_pose(self) -> tuple[Any, Any]:
        with self._lock:
            return self.sim.object_pose()

    def trial_truth(self) -> dict[str, Any]:
        with self._lock:
            return self.sim.trial_truth()

    # ----------------------------------------------------------- frames

    def handle(self, msg: can.Message) -> list[can.Message]:
        """The replies to one received frame; never raises (problems are counted)."""
        with self._lock:
            self.stats.received += 1
            try:
                return self._dispatch(msg)
            except Refused as e:
                return self._note("refused", str(e))
            except Exception as e:  # noqa: BLE001 - the emulator must outlive its own bugs
                log.exception("wam emulator: error handling %s", msg)
                return self._note("errors", f"{type(e).__name__}: {e}")

    def wait_idle(self, timeout: float) -> bool:
        """Wait until every frame on the bus so far is answered; False after `timeout` [s].

        What a lockstep bus end waits for before it reads (`EmulatedWamBus`), so that
        replies never miss the driver's reply timeout however loaded the machine.
        """
        with self._idle:
            return self._idle.wait_for(lambda: self._done >= self._bus.delivered or self._stop.is_set(), timeout)

    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self._bus.recv(0.05)
                if msg is None:
                    continue
                try:
                    for reply in self.handle(msg):
                        self._bus.send(reply)
                        self.stats.replies += 1
                finally:
                    with self._idle:
                        self._done += 1
                        self._idle.notify_all()
            except Exception as e:  # noqa: BLE001 - keep serving
                if self._stop.is_set():
                    return
                self._note("errors", f"bus: {type(e).__name__}: {e}")

    def _dispatch(self, msg: can.Message) -> list[can.Message]:
        if msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id or msg.is_fd:
            return self._note("unknown", "not a classic standard data frame")
        from_id, to_id = pr.decode_bus_id(msg.arbitration_id)
        if from_id != pr.HOST_ID:
            self.stats.ignored += 1
            return []
        targets = GROUPS.get(to_id) or ((to_id,) if to_id in NODES else None)
        if targets is None:
            return self._note("unknown", f"to {to_id:#x}: no such node or group on the WAM's bus")
        data = bytes(msg.data)
        if not data:
            return self._note("malformed", f"to {to_id:#x}: empty payload")
        prop = data[0] & pr.PROPERTY_MASK
        if not data[0] & pr.SET_MASK:
            if len(data) != 1:
                return self._note("malformed", f"to {to_id:#x}: GET of {len(data)} bytes, expected 1")
            out: list[can.Message] = []
            if to_id == pr.Group.WAM and prop == M.P:
                self._tick()
                if self.noise_every and self.stats.ticks % self.noise_every == 0:
                    out.append(self._noise())
            for n in targets:
                if n not in self.silent:
                    out += self._get(n, prop)
            return out
        packed = {pr.Group.LOWER_WAM: 8, pr.Group.UPPER_WAM: 7}.get(to_id)  # type: ignore[call-overload]
        if packed is not None and len(data) == packed:
            return self._packed_torques(targets, prop, data)
        if len(data) not in (4, 6) or data[1] != 0:
            return self._note("malformed", f"to {to_id:#x}: SET of {len(data)} bytes {data.hex()}")
        value = int.from_bytes(data[2:], "little", signed=True)
        for n in targets:
            if n not in self.silent:
                self._set(n, prop, value)
        return []

    def _get(self, node: int, prop: int) -> list[can.Message]:
        try:
            return self._answer(node, prop)
        except Refused as e:
            return self._note("refused", str(e))

    def _answer(self, node: int, prop: int) -> list[can.Message]:
        if node == pr.SAFETY_NODE:
            return [_reply(node, pr.Group.OTHER, pr.encode_property_reply(prop, self.safety.get(prop)))]
        if node == pr.FT_NODE:
            if prop == pr.FtProp.FT:
                force, torque, status = ft_reading(self.sim, self.ft.offset)
                return [
                    _reply(node, pr.Group.FT_FORCE, pr.encode_triplet(force, status)),
                    _reply(node, pr.Group.FT_TORQUE, pr.encode_triplet(torque, status)),
                ]
            if prop == pr.FtProp.A:
                return [_reply(node, pr.Group.FT_ACCEL, pr.encode_triplet(accel_reading(self.sim)))]
            return [_reply(node, pr.Group.OTHER, pr.encode_property_reply(prop, self.ft.get(prop)))]
        puck = self.pucks[node]
        puck.check_get(prop)
        if prop == M.P:
            if node in pr.HAND_NODES:
                payload = pr.encode_position(*self.hand.positions(node))
            else:
                i = pr.ARM_NODES.index(node)
                payload = pr.encode_position(units.arm_counts(self.sim.sensed.q)[i] + self.arm_offset[node])
            return [_reply(node, pr.Group.MOTOR_POSITION, payload)]
        value = puck.props[prop]
        if node in pr.HAND_NODES and prop == M.SG:
            value = self.hand.strain(node)
        elif node in pr.HAND_NODES and prop == M.MODE:
            value = self.hand.mode(node)
        elif prop == M.MODE:  # arm pucks: in torque mode exactly while the WAM is ACTIVE
            value = pr.MotorMode.TORQUE if self.safety.mode is SafetyMode.ACTIVE else pr.MotorMode.IDLE
        return [_reply(node, pr.Group.OTHER, pr.encode_property_reply(prop, value))]

    def _set(self, node: int, prop: int, value: int) -> None:
        try:
            if node == pr.SAFETY_NODE:
                self.safety.set(prop, value)
                self._sync_safety()
            elif node == pr.FT_NODE:
                self.ft.check_set(prop, value)  # SET FT 0: zero at the present load
                self.ft.offset = tare_offset(self.sim)
                self.ft.tares += 1
            else:
                self._set_motor(self.pucks[node], prop, value)
        except Refused as e:
            self._note("refused", str(e))

    def _set_motor(self, puck: MotorPuck, prop: int, value: int) -> None:
        puck.check_set(prop, value)
        node = puck.node
        if prop == M.P and node in pr.ARM_NODES:
            i = pr.ARM_NODES.index(node)
            self.arm_offset[node] = value - units.arm_counts(self.sim.sensed.q)[i]
            return
        if prop == M.STAT:
            puck.props[M.STAT] = value  # 2 wakes the puck; 0 sends it back to its monitor
            return
        if prop == M.T and node in pr.ARM_NODES:
            self.torques[node] = value
        if prop != M.P and prop != M.CMD:
            puck.props[prop] = value
        if node in pr.HAND_NODES:
            self.hand.on_set(node, prop, value)

    def _packed_torques(self, targets: tuple[int, ...], prop: int, data: bytes) -> list[can.Message]:
        if prop != M.T:
            return self._note("refused", f"packed values of property {prop}; the pucks take T (42)")
        _, values = pr.unpack_torques(data, len(targets))
        for n, v in zip(targets, values, strict=True):
            if n not in self.silent and self.pucks[n].awake:
                self.torques[n] = v
        if self.attendant and self.safety.mode is SafetyMode.IDLE:
            # torques stream to an IDLE WAM: the person at the pendant activates it
            self.safety.shift_activate()
            self.activations += 1
            self._sync_safety()
        return []

    # ---------------------------------------------------------- physics

    def _tick(self) -> None:
        """One control period: the pucks' torques (if ACTIVE) act, the sim steps."""
        sim = self.sim
        if self.safety.mode is SafetyMode.ACTIVE:
            mt = np.array([self.pucks[n].props[M.MT] for n in pr.ARM_NODES], dtype=float)
            pt = np.clip(np.array([self.torques[n] for n in pr.ARM_NODES], dtype=float), -mt, mt)
            ipnm = np.array([self.pucks[n].ipnm for n in pr.ARM_NODES], dtype=float)
            sim.arm.command_torque(ArmCommand(tau=units.arm_joint_torques(pt, ipnm)))
        sim.cycle()
        self.hand.after_step()
        self.stats.ticks += 1

    def _noise(self) -> can.Message:
        """One malformed reply of arm puck 1 or the F/T sensor (`noise_every`)."""
        kind = self.noise_sent % 3
        self.noise_sent += 1
        if kind == 0:
            return _reply(pr.ARM_NODES[0], pr.Group.MOTOR_POSITION, b"\x01\x02")
        if kind == 1:
            return _reply(pr.ARM_NODES[0], pr.Group.OTHER, bytes([pr.SET_MASK | M.MODE]))
        return _reply(pr.FT_NODE, pr.Group.FT_FORCE, b"\x01\x02\x03")

    def _sync_safety(self) -> None:
        """The sim's lifecycle follows the safety module: torques act only while ACTIVE."""
        active = self.safety.mode is SafetyMode.ACTIVE
        if active and self.sim.lifecycle is Lifecycle.INACTIVE:
            self.sim.activate()
        elif not active and self.sim.lifecycle is Lifecycle.ACTIVE:
            self.sim.deactivate()  # the sim holds the arm; the hand's moves stop
            self.hand.reset()

    # ------------------------------------------------------------ notes

    def _note(self, kind: str, reason: str) -> list[can.Message]:
        setattr(self.stats, kind, getattr(self.stats, kind) + 1)
        self.stats.reasons[reason] += 1
        n = getattr(self.stats, kind)
        if n <= LOG_FIRST or n % LOG_EVERY == 0:
            log.warning("wam emulator on %s: %s frame #%d: %s", self.channel, kind, n, reason)
        return []


def _reply(node: int, group: int, data: bytes) -> can.Message:
    return can.Message(arbitration_id=pr.encode_bus_id(node, group), data=data, is_extended_id=False)
