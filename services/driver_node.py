"""The driver process: one HAL driver, its control loop and its queryables.

Every control tick it applies the newest command (through `DriverCore`'s
limits and watchdog), cycles the driver and publishes the state. Zenoh
callbacks only decode and queue; the driver is touched by the loop thread
alone, which also answers the queued requests (arm, hold, e-stop, reset).

Run: ``python -m grasp_hal.services.driver_node --json '{"driver": "sim", ...}'``.
Exit codes: 0 clean stop, 2 bad config, 3 the driver could not be configured.
"""

from __future__ import annotations

import os

# offscreen rendering (sim/video) without a display; must precede `import mujoco`
os.environ.setdefault("MUJOCO_GL", "egl")

import gc
import logging
import queue
import sys
import threading
import time
from collections import OrderedDict, deque
from typing import Any

import numpy as np
import zenoh

from grasp_hal.hal.driver import Driver
from grasp_hal.hal.errors import ConfigurationError, MessageError
from grasp_hal.hal.messages import CommandMsg, Mode, encode_state
from grasp_hal.hal.simulation import Diagnostics
from grasp_hal.runtime.driver_core import DriverCore
from grasp_hal.services.capability_requests import CAPABILITY_REQUESTS, CapabilityRequests
from grasp_hal.services.command_faults import CommandFaults
from grasp_hal.services.command_intake import CommandIntake
from grasp_hal.services.configs import node_entry, renice
from grasp_hal.services.driver_config import (
    EXIT_CONFIG,
    EXIT_DRIVER,
    DriverNodeConfig,
    build_driver,
    resolve_latency,
    simulated,
)
from grasp_hal.services.driver_requests import DriverRequests
from grasp_hal.services.keys import Keys
from grasp_hal.services.replies import MSGPACK
from grasp_hal.services.stats import Percentiles
from grasp_hal.services.zenoh_config import open_session

log = logging.getLogger("grasp.driver")

#: GIL hand-over interval [s]: short, so a callback thread waits little for the loop.
SWITCH_INTERVAL = 0.0005


class DriverNode(CommandIntake, DriverRequests, CapabilityRequests):
    """The loop and the Zenoh side of one driver."""

    def __init__(self, config: DriverNodeConfig, driver: Driver, stop: threading.Event) -> None:
        self.config = config
        self.keys = Keys(config.robot)
        self.driver = driver
        self.stop = stop
        self.period = float(driver.control_period)
        settings = config.driver
        try:
            core = settings.core.core_config(self.period, settings.limits, resolve_latency(config, driver),
                                             settings.core.latency_jitter if simulated(driver) else 0.0)
        except ValueError as exc:
            raise ConfigurationError(f"driver.core.{exc}") from None
        self.core = DriverCore(driver, core)
        self.requests: queue.SimpleQueue[tuple[str, Any, dict[str, Any], bool]] = (
            queue.SimpleQueue()
        )
        self.wake = threading.Event()
        self._lock = threading.Lock()
        # received: decoded (a command or its error), or bytes the loop decodes
        self._pending: list[CommandMsg | MessageError | bytes] = []
        self._newest_seq = -1
        # the commands received lately, by the seq they answer: a copy is a duplicate, and
        # lockstep waits for the one of the state the next period needs
        self._recent: OrderedDict[int, bytes] = OrderedDict()
        self.conflicts = 0
        self.duplicates = 0
        self.superseded = 0
        self._published = -1  # seq of the last state published
        self.received = 0  # commands with a readable seq
        self.dropped = 0
        self.future = 0
        self.last_drop = ""
        self.overruns = 0
        self.lockstep_missed = 0
        self.lockstep_resent = 0
        self._last_payload = b""
        self._payloads: deque[tuple[int, bytes]] = deque(maxlen=16)  # recent states, to re-send
        self._deferred: list[tuple[str, Any, dict[str, Any], bool]] = []  # looks awaiting their state
        self.latency = Percentiles()  # state publish -> command arrival [s]
        self.tick_time = Percentiles()  # one tick's work [s]
        self._ring = 4096
        self._pub_seq = np.full(self._ring, -1, dtype=np.int64)
        self._pub_t = np.zeros(self._ring)
        self.perception: dict[str, Any] | None = None
        self._ppid = os.getppid()
        self._orphan_at: float | None = None
        self._supervisor_seen = False
        self.handlers = self._build_handlers()
        self.command_faults = CommandFaults.from_env()
        if self.command_faults is not None:
            log.warning("TEST-ONLY command fault injection: %s", self.command_faults.describe())

    # ------------------------------------------------------------- parent

    def _check_parent(self) -> None:
        if self.config.supervised and self._orphan_at is None and os.getppid() != self._ppid:
            self._orphaned("supervisor lost (parent exited)")

    def _orphaned(self, reason: str) -> None:
        if not self.config.supervised or self._orphan_at is not None:
            return
        log.error("%s: holding, then exiting in %.1f s", reason, self.config.orphan_grace_s)
        self.core.hold(reason)
        self._orphan_at = time.monotonic() + self.config.orphan_grace_s

    # ------------------------------------------------------------- the loop

    def run(self, session: zenoh.Session) -> None:
        k = self.keys
        self.state_pub = session.declare_publisher(
            k.state,
            encoding=MSGPACK,
            express=True,
            priority=zenoh.Priority.REAL_TIME,
            congestion_control=zenoh.CongestionControl.DROP,
        )
        self.perception_pub = session.declare_publisher(k.perception, encoding=MSGPACK)
        # keep every declaration referenced: a dropped token is undeclared
        on_command = self._on_command
        if self.command_faults is not None:  # test-only transport faults (env)
            on_command = self.command_faults.wrap(self._on_command_bytes)
        self._decl: list[Any] = [
            session.declare_subscriber(k.command, on_command),
            session.declare_subscriber(k.estop, self._on_estop_topic),
        ]
        served = [
            ("arm", k.arm),
            ("hold", k.hold),
            ("estop", k.estop),
            ("status", k.driver_status),
            ("perception", k.driver_perception),
        ]
        for kind, (key, capability, refused) in CAPABILITY_REQUESTS.items():
            # a request the driver cannot serve is refused where nothing else would answer
            # it (sim/*); `perceive` is left to an outside perception source
            if refused or isinstance(self.driver, capability):
                served.append((kind, getattr(k, key)))
        for kind, key in served:
            self._decl.append(session.declare_queryable(key, self._on_query(kind), complete=True))
        if self.config.supervised:
            self._decl.append(
                session.liveliness().declare_subscriber(
                    k.alive("supervisor"), self._on_supervisor, history=True
                )
            )
        self._decl.append(session.liveliness().declare_token(k.alive("driver")))
        log.info(
            "driver %s ready: robot %s, clock %s, period %.1f ms",
            self.config.driver.name,
            self.config.robot,
            self.core.config.clock,
            self.period * 1e3,
        )
        self._deadline = time.monotonic()
        while not self.stop.is_set():
            if self._orphan_at is not None and time.monotonic() > self._orphan_at:
                log.error("orphaned: exiting")
                break
            self._tick()
            self._wait()

    def _tick(self) -> None:
        t0 = time.monotonic()
        self._handle_requests()
        self._check_parent()
        state = self.core.tick(self._take_commands(), time.monotonic())
        if not self.core.publishes(state.seq):
            self.tick_time.add(time.monotonic() - t0)
            return  # the joint servo carries the arm until the controller's next state
        payload = encode_state(state)
        i = state.seq % self._ring
        self._published = state.seq
        self._pub_seq[i], self._pub_t[i] = state.seq, time.monotonic()
        self._last_payload = payload
        self._payloads.append((state.seq, payload))
        self.state_pub.put(payload)
        self.tick_time.add(time.monotonic() - t0)

    def _wait(self) -> None:
        """Until the next tick: the wall-clock deadline, or (lockstep, ACTIVE) the
        command answering the state just published. Requests are served meanwhile."""
        lockstep = self.core.config.clock == "lockstep" and self.core.mode == Mode.ACTIVE
        now = time.monotonic()
        if lockstep:
            until = now + self.config.driver.core.lockstep_wait
            resend_at = now + self.config.driver.core.lockstep_resend
        else:
            self._deadline += self.period
            if self._deadline < now:
                self.overruns += 1
                if now - self._deadline > self.period:
                    self._deadline = now  # far behind: re-anchor rather than burst
            until = self._deadline
        while not self.stop.is_set():
            self._handle_requests()
            if lockstep:
                if self.core.mode != Mode.ACTIVE:
                    break
                # pipelined: the next period needs the command of an earlier state (the
                # modelled latency), so the controller computes while the sim steps on
                need = self.core.needed_seq()
                if need < self.core.arm_seq or need <= self.core.cmd_seq or need in self._recent:
                    break
            now = time.monotonic()
            remaining = until - now
            if remaining <= 0:
                if lockstep:
                    self.lockstep_missed += 1
                break
            if lockstep:
                if now >= resend_at:  # the state or its command was lost: ask again (same seq)
                    self.lockstep_resent += 1
                    self.state_pub.put(self._payload_of(self.core.needed_seq()))
                    resend_at = now + self.config.driver.core.lockstep_resend
                remaining = min(remaining, max(0.0, resend_at - now))
            self.wake.wait(remaining)
            self.wake.clear()
        if lockstep:
            self._deadline = time.monotonic()

    def _payload_of(self, seq: int) -> bytes:
        """The published state `seq` (one of the last few), else the newest."""
        for s, payload in reversed(self._payloads):
            if s == seq:
                return payload
        return self._last_payload

    # ------------------------------------------------------------ reporting

    def _reset_stats(self) -> None:
        self.latency = Percentiles()
        self.tick_time = Percentiles()
        self.overruns = 0
        self.lockstep_missed = 0
        self.lockstep_resent = 0
        self.core.count.missed = 0
        self.core.count.ticks = 0
        self.core.count.applied = 0
        self.core.count.max_age = 0

    def status(self) -> dict[str, Any]:
        return {
            **self.core.status(),
            "driver": self.config.driver.name,
            "robot": self.config.robot,
            "pid": os.getpid(),
            "received": self.received,
            "dropped": self.dropped,
            "future": self.future,
            "conflicts": self.conflicts,
            "duplicates": self.duplicates,
            "superseded": self.superseded,
            "last_drop": self.last_drop,
            "overruns": self.overruns,
            "lockstep_missed": self.lockstep_missed,
            "lockstep_resent": self.lockstep_resent,
            "latency_us": self.latency.summary(1e6),
            "tick_us": self.tick_time.summary(1e6),
            **({} if self.command_faults is None else {"fault_injection": self.command_faults.status()}),
            **({"device": self.driver.diagnostics()} if isinstance(self.driver, Diagnostics) else {}),
        }



def main(config: DriverNodeConfig, stop: threading.Event | None = None) -> int:
    stop = stop or threading.Event()
    sys.setswitchinterval(SWITCH_INTERVAL)
    renice(config.nice)
    try:
        driver = build_driver(config)
    except ConfigurationError as exc:
        print(f"grasp-hal driver: {exc}", file=sys.stderr, flush=True)
        return EXIT_DRIVER
    try:
        try:
            node = DriverNode(config, driver, stop)
        except (ConfigurationError, ValueError) as exc:
            print(f"grasp-hal driver: {exc}", file=sys.stderr, flush=True)
            return EXIT_CONFIG
        gc.collect()
        gc.freeze()  # what start-up built stays: the collector need not walk it every tick
        with open_session(config.zenoh) as session:
            node.run(session)
    finally:
        driver.shutdown()
    log.info("driver stopped")
    return 0


def entry(argv: list[str] | None = None) -> int:
    return node_entry(argv, "python -m grasp_hal.services.driver_node", __doc__, DriverNodeConfig, "driver", main,
                      EXIT_CONFIG)


if __name__ == "__main__":
    sys.exit(entry())
