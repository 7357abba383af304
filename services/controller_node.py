"""The controller process: the engine stepped on every state, primitives as queryables.

On each state message it publishes ``engine.step(state)`` on ``command``, from
a stepping thread fed by a one-slot ring (newest state only: a step that runs
late skips a state rather than falling behind; in lockstep the driver waits). A
primitive request starts a goal at once (a second one gets ``busy``), arms an
IDLE driver, and is answered when the goal ends, from a waiter thread that
keeps the query. If the driver disappears (liveliness, or no state for
`driver_lost_ms`) the goal is aborted and the caller gets a ``driver_lost``
error reply.

Run: ``python -m grasp_hal.services.controller_node --json '{"robot": "wam0", ...}'``.
"""

from __future__ import annotations

import gc
import logging
import os
import sys
import threading
import time
from collections import OrderedDict
from typing import Any

import zenoh

from grasp_hal.control.engine import Engine
from grasp_hal.hal.errors import MessageError
from grasp_hal.hal.messages import Mode, StateMsg, decode_state, encode_command
from grasp_hal.services.configs import ConfigError, node_entry, renice
from grasp_hal.services.controller_config import EXIT_CONFIG, ControllerNodeConfig, load_registry
from grasp_hal.services.controller_requests import DRIVER_LOST, SHUTDOWN, SUPERVISOR_LOST, ControllerRequests
from grasp_hal.services.keys import Keys
from grasp_hal.services.replies import MSGPACK, serve
from grasp_hal.services.stats import Percentiles
from grasp_hal.services.zenoh_config import open_session

log = logging.getLogger("grasp.controller")

#: States whose commands are kept to answer a re-sent state again.
ANSWERED = 32
#: Lockstep: states within this many of the last one stepped are put in order.
LOCKSTEP_WINDOW = 256
#: Lockstep: how long later states wait for a missing one (the driver re-sends it after
#: `lockstep_resend_s`, 50 ms, when it needs its command) [s].
LOCKSTEP_GAP_WAIT_S = 0.5


class ControllerNode(ControllerRequests):
    def __init__(self, config: ControllerNodeConfig, engine: Engine, stop: threading.Event) -> None:
        self.config = config
        self.keys = Keys(config.robot)
        self.engine = engine
        self.stop = stop
        self.lock = threading.Lock()  # engine.step / start / abort never overlap
        self.last_state: StateMsg | None = None
        self.last_state_at = 0.0
        self.bad_states = 0
        self.step_errors = 0
        self.states = 0
        self.skipped = 0  # states never stepped because a newer one was waiting
        self.repeats = 0  # states received again (lockstep re-sends), answered from the cache
        # the commands of the last few states, by the state's bytes: a state received again
        # (lockstep: the driver asks again when a state or a command was lost) is answered
        # with the command already computed, so the engine steps once per state
        self._answered: OrderedDict[bytes, bytes] = OrderedDict()
        # lockstep: states that came before one lost on the way, held until it comes again
        self._early: dict[int, tuple[bytes, StateMsg, float]] = {}
        self._early_until = 0.0
        self.step_time = Percentiles()  # decode + step + encode + put [s]
        self.gap = Percentiles()  # between state arrivals [s]
        self.perception_msg: dict[str, Any] | None = None
        self._waiters: list[threading.Thread] = []
        self._ppid = os.getppid()
        self._driver_seen = False
        self._supervisor_seen = False
        engine.perceiver = self._look_again

    # ------------------------------------------------------------- the tick

    def _state_loop(self) -> None:
        sub = self._state_sub
        while not self.stop.is_set():
            try:
                if self._early:  # lockstep: a state was lost on the way; the driver sends it again
                    sample = sub.try_recv()
                    if sample is None:
                        if time.monotonic() > self._early_until:
                            self._step_early()  # never came: go on without it
                        else:
                            time.sleep(0.0005)
                        continue
                else:
                    sample = sub.recv()
            except zenoh.ZError:  # the session closed under us
                return
            if self.stop.is_set():
                return
            try:
                self._on_state(sample)
            except Exception:  # keep stepping: one bad tick must not end the loop
                log.exception("state handling failed")

    def _step_early(self) -> None:
        """Step the states held back for a missing one, in order (skipping it)."""
        early, self._early = self._early, {}
        for seq in sorted(early):
            raw, state, t = early[seq]
            self._step(raw, state, t)

    def _on_state(self, sample: zenoh.Sample) -> None:
        t = time.monotonic()
        raw = sample.payload.to_bytes()
        again = self._answered.get(raw)
        if again is not None:
            self.repeats += 1
            self.last_state_at = t
            try:
                self.cmd_pub.put(again)
            except zenoh.ZError:
                pass
            return
        try:
            state = decode_state(raw)
        except MessageError as exc:
            self.bad_states += 1
            if self.bad_states < 5:
                log.warning("bad state dropped: %s", exc)
            return
        prev = self.last_state
        if self.config.clock == "lockstep" and prev is not None:
            # pipelined lockstep: every ACTIVE state is stepped, in order (the trial must
            # not depend on a message lost on the way)
            if prev.seq - LOCKSTEP_WINDOW < state.seq <= prev.seq:
                return  # an older state, not one we answered lately: never step backwards
            # (the driver publishes every `every`-th state: the controller's own period)
            if (state.seq > prev.seq + state.every and state.mode == Mode.ACTIVE
                    and state.seq - prev.seq < LOCKSTEP_WINDOW):
                if not self._early:
                    self._early_until = t + LOCKSTEP_GAP_WAIT_S
                self._early[state.seq] = (raw, state, t)
                return
        self._step(raw, state, t)
        if self._early:
            while self._early and min(self._early) <= self.last_state.seq + self.last_state.every:  # type: ignore[union-attr]
                raw, state, t = self._early.pop(min(self._early))
                self._step(raw, state, t)

    def _step(self, raw: bytes, state: StateMsg, t: float) -> None:
        prev = self.last_state
        if prev is not None and state.seq > prev.seq + state.every:
            # realtime and late: the newest state wins
            self.skipped += (state.seq - prev.seq) // state.every - 1
        # (a goal interrupted by a reset, ACTIVE -> IDLE, is ended by the engine itself)
        try:
            with self.lock:
                cmd = self.engine.step(state)
        except Exception as exc:  # no command: the driver's watchdog holds
            self.step_errors += 1
            log.exception("engine.step failed")
            self._abort(f"controller error: {type(exc).__name__}: {exc}")
            return
        payload = encode_command(cmd)
        self._answered[raw] = payload
        if len(self._answered) > ANSWERED:
            self._answered.popitem(last=False)
        try:
            self.cmd_pub.put(payload)
        except zenoh.ZError:  # the session is closing
            return
        if self.last_state_at:
            self.gap.add(t - self.last_state_at)
        self.last_state, self.last_state_at = state, t
        self.states += 1
        self.step_time.add(time.monotonic() - t)

    def _abort(self, reason: str) -> None:
        if not self.engine.busy:
            return
        log.warning("aborting the goal: %s", reason)
        with self.lock:
            self.engine.abort(reason)

    def _on_driver(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            self._driver_seen = True
        elif self._driver_seen:
            self._abort(f"{DRIVER_LOST} (its liveliness token vanished)")

    def _on_supervisor(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            self._supervisor_seen = True
        elif self._supervisor_seen:
            self._orphaned("liveliness token vanished")

    def _orphaned(self, how: str) -> None:
        log.error("%s (%s): stopping", SUPERVISOR_LOST, how)
        self._abort(f"{SUPERVISOR_LOST} ({how})")
        self.stop.set()

    # ------------------------------------------------------------- the loop

    def run(self, session: zenoh.Session) -> None:
        self.session = session
        k = self.keys
        self.cmd_pub = session.declare_publisher(
            k.command,
            encoding=MSGPACK,
            express=True,
            priority=zenoh.Priority.REAL_TIME,
            congestion_control=zenoh.CongestionControl.DROP,
        )
        self.events_pub = session.declare_publisher(k.events, encoding=MSGPACK)
        # real time: the newest state only, a slow step skips states instead of falling
        # behind; lockstep (pipelined): every state in order, as the driver publishes the
        # next ones while a step computes or waits for a look (it runs at most the modelled
        # latency ahead while ACTIVE; a ring never blocks Zenoh's thread when idle)
        handler = zenoh.handlers.RingChannel(64 if self.config.clock == "lockstep" else 1)
        self._state_sub = session.declare_subscriber(k.state, handler)
        stepper = threading.Thread(target=self._state_loop, name="step", daemon=True)
        stepper.start()
        self._decl: list[Any] = [
            session.declare_subscriber(k.perception, self._on_perception),
            session.declare_queryable(k.primitive_any, self._on_primitive, complete=True),
            session.declare_queryable(
                k.cancel, lambda q: serve(q, "cancel", self._cancel), complete=True
            ),
            session.declare_queryable(k.series_any, self._on_series, complete=True),
            session.declare_queryable(
                k.controller_status,
                lambda q: serve(q, "controller/status", self._status),
                complete=True,
            ),
            session.declare_queryable(
                k.perception, lambda q: serve(q, "perception", self._perception), complete=True
            ),
            session.liveliness().declare_subscriber(
                k.alive("driver"), self._on_driver, history=True
            ),
        ]
        if self.config.supervised:
            self._decl.append(
                session.liveliness().declare_subscriber(
                    k.alive("supervisor"), self._on_supervisor, history=True
                )
            )
        threading.Thread(target=self._fetch_perception, daemon=True).start()
        self._decl.append(session.liveliness().declare_token(k.alive("controller")))
        log.info(
            "controller ready: robot %s, primitives %s",
            self.config.robot,
            sorted(self.engine.primitives),
        )
        lost_s = self.config.driver_lost_ms / 1e3
        while not self.stop.wait(0.005):
            if (
                self.engine.busy
                and self.last_state_at
                and time.monotonic() - self.last_state_at > lost_s
            ):
                self._abort(f"{DRIVER_LOST}: no state for {self.config.driver_lost_ms:.0f} ms")
            if self.config.supervised and os.getppid() != self._ppid:
                self._orphaned("parent exited")
        self._abort(SHUTDOWN)
        slow = _SlowSteps()  # the supervisor kills a controller not gone in 5 s: say what took long
        for w in self._waiters:
            w.join(timeout=1.0)
        slow.step("waiting for the goals' replies", [w.name for w in self._waiters if w.is_alive()])
        # wake the stepper (blocked in recv) with a sample only this session sees
        session.put(k.state, b"", allowed_destination=zenoh.Locality.SESSION_LOCAL)
        stepper.join(timeout=2.0)
        slow.step("stopping the stepping thread", ["step"] if stepper.is_alive() else [])
        self._decl.append(self._state_sub)
        for d in self._decl:  # no callback may run into a closed session
            try:
                d.undeclare()
            except zenoh.ZError:
                pass
        slow.step("undeclaring", [])


class _SlowSteps:
    """Logs a shutdown step that took longer than `limit_s`, with the threads still alive."""

    def __init__(self, limit_s: float = 0.5) -> None:
        self.limit_s = limit_s
        self.t = time.monotonic()

    def step(self, what: str, alive: list[str]) -> None:
        now = time.monotonic()
        if now - self.t > self.limit_s or alive:
            log.warning("stopping: %s took %.1f s%s", what, now - self.t,
                        f" (still running: {', '.join(alive)})" if alive else "")
        self.t = now


def main(config: ControllerNodeConfig, stop: threading.Event | None = None) -> int:
    stop = stop or threading.Event()
    sys.setswitchinterval(0.0005)  # the stepping thread waits little for other threads
    renice(config.nice)
    try:
        registry = load_registry(config.primitives)
    except ConfigError as exc:
        print(f"grasp-hal controller: {exc}", file=sys.stderr)
        return EXIT_CONFIG
    engine = Engine(primitives=registry, dt=config.dt)
    gc.collect()
    gc.freeze()  # what start-up built stays: the collector need not walk it every step
    with open_session(config.zenoh) as session:
        ControllerNode(config, engine, stop).run(session)
        slow = _SlowSteps()
    slow.step("closing the Zenoh session", [t.name for t in threading.enumerate()
                                           if t is not threading.current_thread() and not t.daemon])
    log.info("controller stopped")
    return 0


def entry(argv: list[str] | None = None) -> int:
    return node_entry(argv, "python -m grasp_hal.services.controller_node", __doc__, ControllerNodeConfig, "controller",
                      main, EXIT_CONFIG)


if __name__ == "__main__":
    sys.exit(entry())
