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
import importlib
import logging
import math
import os
import sys
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any

import msgpack
import zenoh

from grasp_hal.control.engine import Engine, EngineError
from grasp_hal.control.perception import parse_perception
from grasp_hal.hal.errors import MessageError
from grasp_hal.hal.messages import (
    Mode,
    StateMsg,
    decode_reply,
    decode_state,
    encode_command,
    encode_reply,
    unpack,
)
from grasp_hal.services.configs import ConfigError, node_entry, renice
from grasp_hal.services.keys import Keys
from grasp_hal.services.replies import (
    MSGPACK,
    RequestError,
    finish,
    get_bool,
    get_str,
    looks_json,
    only_keys,
    parse_request,
    payload_of,
    serve,
)
from grasp_hal.services.stats import Percentiles
from grasp_hal.services.zenoh_config import DEFAULT_ENDPOINT, ZenohConfig, open_session

log = logging.getLogger("grasp.controller")

EXIT_CONFIG = 2
DRIVER_LOST = "driver lost"
SHUTDOWN = "controller shutting down"
SUPERVISOR_LOST = "supervisor lost"
#: States whose commands are kept to answer a re-sent state again.
ANSWERED = 32
#: Lockstep: states within this many of the last one stepped are put in order.
LOCKSTEP_WINDOW = 256
#: Lockstep: how long later states wait for a missing one (the driver re-sends it after
#: `lockstep_resend_s`, 50 ms, when it needs its command) [s].
LOCKSTEP_GAP_WAIT_S = 0.5


@dataclass(frozen=True)
class ControllerNodeConfig:
    """Config of the controller process.

    Attributes:
        robot: robot id.
        primitives: ``module:ATTRIBUTE`` of the primitive registry (name -> function).
        dt: control period the engine integrates with [s] (the driver's).
        driver_lost_ms: no state this long during a goal aborts it [ms].
        arm_timeout_s: how long to wait for the driver to arm [s].
        supervised: exit when the parent supervisor disappears.
        nice: scheduling priority change at start (negative: more CPU; needs privileges).
        clock: the driver's clock (``realtime`` or ``lockstep``). On the lockstep
            clock a primitive's "look again" is awaited in the tick, before its
            command goes out: the driver, waiting for that command, answers at the
            state the look was asked at, so a trial does not depend on which of the
            two messages arrives first.
        zenoh: how to join the network.
    """

    robot: str = "wam0"
    primitives: str = "grasp_hal.control.primitives:PRIMITIVES"
    dt: float = 0.002
    driver_lost_ms: float = 100.0
    arm_timeout_s: float = 2.0
    supervised: bool = False
    nice: int = 0
    clock: str = "realtime"
    zenoh: ZenohConfig = field(
        default_factory=lambda: ZenohConfig(
            mode="peer", listen=("tcp/127.0.0.1:0",), connect=(DEFAULT_ENDPOINT,)
        )
    )

    def __post_init__(self) -> None:
        Keys(self.robot)
        if self.clock not in ("realtime", "lockstep"):
            raise ValueError(f"clock: expected 'realtime' or 'lockstep', got {self.clock!r}")
        if not isinstance(self.primitives, str) or ":" not in self.primitives:
            raise ValueError(f"primitives: expected 'module:ATTRIBUTE', got {self.primitives!r}")
        for name, lo, hi in (
            ("dt", 1e-4, 0.1),
            ("driver_lost_ms", 5.0, 60_000.0),
            ("arm_timeout_s", 0.05, 60.0),
        ):
            v = getattr(self, name)
            if (
                isinstance(v, bool)
                or not isinstance(v, (int, float))
                or not math.isfinite(v)
                or not lo <= v <= hi
            ):
                raise ValueError(f"{name}: expected a number in [{lo}, {hi}], got {v!r}")


def load_registry(spec: str) -> dict[str, Any]:
    module_name, _, attr = spec.partition(":")
    try:
        registry = getattr(importlib.import_module(module_name), attr)
    except (ImportError, AttributeError) as exc:
        raise ConfigError(f"primitives: cannot load {spec!r} ({exc})") from None
    if not isinstance(registry, dict) or not registry:
        raise ConfigError(f"primitives: {spec!r} is not a non-empty map of name -> primitive")
    return dict(registry)


class ControllerNode:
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

    # ------------------------------------------------------------ requests

    def _on_primitive(self, query: zenoh.Query) -> None:
        name = str(query.key_expr).rsplit("/", 1)[-1]
        as_json = looks_json(payload_of(query))
        try:
            request, as_json = parse_request(query, f"primitive/{name}")
            deadline = time.monotonic() + self.config.arm_timeout_s
            while self.last_state is None and time.monotonic() < deadline:
                time.sleep(0.01)  # just started: the peers are still meeting
            self._await_newer_state()
            age_ms = (time.monotonic() - self.last_state_at) * 1e3
            if self.last_state is not None and age_ms > self.config.driver_lost_ms:
                raise RequestError(
                    "not_ready", f"no state from the driver for {age_ms:.0f} ms: is it running?"
                )
            if "perceived" not in request:
                # the driver's copy is the latest reset's: the topic message of a
                # reset the client saw answered may still be on its way to us, and
                # the scene we hold would then be the previous trial's
                self._fetch_perception(timeout=2.0, replace=True)
            with self.lock:
                goal_id = self.engine.start(name, request)
        except RequestError as exc:
            finish(query, exc, as_json)
            return
        except EngineError as exc:
            finish(query, RequestError(exc.code, exc.message), as_json)
            return
        except Exception as exc:
            log.exception("start %s failed", name)
            finish(query, RequestError("internal", f"{name}: {type(exc).__name__}: {exc}"), as_json)
            return
        log.info("goal %s: %s started", goal_id, name)
        self._event({"event": "started", "goal_id": goal_id, "primitive": name, "request": request})
        t = threading.Thread(
            target=self._wait_goal,
            args=(query, goal_id, as_json),
            name=f"goal-{goal_id}",
            daemon=True,
        )
        self._waiters = [w for w in self._waiters if w.is_alive()] + [t]
        t.start()

    def _await_newer_state(self, timeout: float = 0.1) -> None:
        """Start from a state published after the request arrived: a reset or a
        re-arm that the client saw answered may not have reached us yet through
        the state topic (its old mode would decide the start)."""
        s = self.last_state
        if s is None:
            return
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            latest = self.last_state
            if latest is not None and latest.seq > s.seq + s.every:
                return
            time.sleep(0.001)

    def _wait_goal(self, query: zenoh.Query, goal_id: str, as_json: bool) -> None:
        state = self.last_state
        if state is not None and state.mode == Mode.IDLE:
            err = self._arm_driver()
            if err is not None:
                self._abort(f"arm failed: {err}")
                finish(
                    query,
                    RequestError("not_ready", f"cannot arm the driver: {err}", goal_id=goal_id),
                    as_json,
                )
                return
        while (result := self.engine.result(goal_id)) is None:
            time.sleep(0.005)
        log.info(
            "goal %s: %s %s %s",
            goal_id,
            result.get("stage"),
            "succeeded" if result.get("success") else "failed",
            result.get("reason", ""),
        )
        self._event({"event": "finished", **result})
        reason = str(result.get("reason", ""))
        for prefix, code in (
            (DRIVER_LOST, "driver_lost"),
            (SHUTDOWN, "shutdown"),
            (SUPERVISOR_LOST, "supervisor_lost"),
        ):
            if result.get("stage") == "aborted" and reason.startswith(prefix):
                finish(query, RequestError(code, reason, result=result, goal_id=goal_id), as_json)
                return
        finish(query, result, as_json)

    def _event(self, body: dict[str, Any]) -> None:
        try:
            self.events_pub.put(encode_reply({"wall": time.time(), **body}, as_json=False))
        except Exception as exc:  # events are for recording: never fail a goal for them
            log.warning("event not published: %s", exc)

    def _arm_driver(self) -> str | None:
        """Arm the driver; None when it is ACTIVE, else why not."""
        try:
            replies = list(
                self.session.get(
                    self.keys.arm, payload=msgpack.packb({}), timeout=self.config.arm_timeout_s
                )
            )
        except Exception as exc:
            return f"{type(exc).__name__}: {exc}"
        if not replies:
            return "the driver does not answer (is it running?)"
        r = replies[0]
        if r.ok is not None:
            return None
        payload = r.err.payload.to_bytes()
        if payload == b"Timeout":
            return f"no answer within {self.config.arm_timeout_s:g} s"
        try:
            return str(decode_reply(payload).get("message", payload))
        except MessageError:
            return payload[:200].decode("utf-8", "replace")

    def _cancel(self, req: dict[str, Any]) -> dict[str, Any]:
        only_keys(req, {"reason"}, "cancel")
        reason = get_str(req, "reason", "cancel") or "cancelled by request"
        return {"cancelled": self.engine.cancel(reason)}

    def _on_series(self, query: zenoh.Query) -> None:
        goal_id = str(query.key_expr).rsplit("/", 1)[-1]

        def handler(req: dict[str, Any]) -> dict[str, Any]:
            only_keys(req, set(), "series")
            series = self.engine.series(goal_id)
            if series is None:
                raise RequestError(
                    "not_found", f"series: no finished goal {goal_id!r} (the newest 20 are kept)"
                )
            return {"goal_id": goal_id, "series": series}

        serve(query, "series", handler)

    def _status(self, req: dict[str, Any]) -> dict[str, Any]:
        only_keys(req, {"reset_stats"}, "controller/status")
        if get_bool(req, "reset_stats", "controller/status"):
            self.step_time, self.gap, self.states = Percentiles(), Percentiles(), 0
            self.skipped = 0
        s = self.last_state
        return {
            "pid": os.getpid(),
            "busy": self.engine.busy,
            "states": self.states,
            "skipped": self.skipped,
            "repeats": self.repeats,
            "bad_states": self.bad_states,
            "step_errors": self.step_errors,
            "driver_mode": None if s is None else s.mode.value,
            "state_age_ms": round((time.monotonic() - self.last_state_at) * 1e3, 3) if s else None,
            "perception": None
            if self.perception_msg is None
            else self.perception_msg.get("object"),
            "primitives": sorted(self.engine.primitives),
            "step_us": self.step_time.summary(1e6),
            "state_gap_us": self.gap.summary(1e6),
        }

    def _perception(self, req: dict[str, Any]) -> dict[str, Any]:
        only_keys(req, set(), "perception")
        if self.perception_msg is None:
            raise RequestError("no_perception", "no perceived scene yet (reset a trial: sim/reset)")
        return self.perception_msg

    def _on_perception(self, sample: zenoh.Sample) -> None:
        try:
            self._set_perception(unpack(sample.payload.to_bytes(), "perception"))
        except (MessageError, ValueError) as exc:
            log.warning("bad perception message ignored: %s", exc)

    def _set_perception(self, msg: dict[str, Any]) -> None:
        if msg == self.perception_msg:
            return  # the driver's copy of the scene the topic already brought
        parsed = parse_perception(msg)
        with self.lock:
            self.engine.perception = parsed
        self.perception_msg = msg
        log.info("perception: %s at %s", msg.get("object"), msg.get("perceived", {}).get("pos"))

    def _look_again(self, goal_id: str, look: int, seq: int) -> None:
        """A primitive asks for a fresh look at state `seq`. From the tick: the query goes
        out now, at the command's priority and before it. On the lockstep clock the
        answer is awaited here, in the tick, before the command goes out: the query
        travels through the router, the command straight to the driver, and a command
        that overtook the query let the driver step on and look ticks late (31 ticks
        once in 700 trials; the retried trial then took another course). The driver
        waits for the command meanwhile and serves the query at that state. In real
        time the answer is awaited in a thread (the robot does not wait)."""
        try:
            replies = self.session.get(self.keys.perceive, payload=msgpack.packb({"at_seq": seq}), timeout=1.0,
                                       priority=zenoh.Priority.REAL_TIME, express=True)
        except Exception as exc:
            log.warning("look again: %s", exc)
            return
        if self.config.clock == "lockstep":
            self._take_look(replies, goal_id, look, seq)
            return
        t = threading.Thread(target=self._take_look, args=(replies, goal_id, look, seq), daemon=True, name="look")
        t.start()

    def _take_look(self, replies: Any, goal_id: str, look: int, seq: int) -> None:
        for r in replies:
            if r.ok is None:
                log.warning("look again: %s", r.err.payload.to_bytes()[:200].decode("utf-8", "replace"))
                continue
            msg = decode_reply(r.ok.payload.to_bytes())
            late = msg.get("late_ticks", 0)
            for k in ("ok", "seq", "late_ticks"):
                msg.pop(k, None)
            try:
                used = self.engine.deliver_perception(goal_id, msg, look)
            except ValueError as exc:
                log.warning("look again: bad scene ignored: %s", exc)
                return
            log.info("look again (goal %s, look %d): %s at %s%s%s", goal_id, look, msg.get("object"),
                     msg.get("perceived", {}).get("pos"), f", taken {late} ticks after state {seq}" if late else "",
                     "" if used else " (not used: the goal has ended or asked again)")
            return
        log.warning("look again: no perception source answers %s", self.keys.perceive)

    def _fetch_perception(self, timeout: float = 2.0, replace: bool = False) -> None:
        """The driver's copy of the latest scene (for a restarted controller, a
        topic message lost while the peers were still meeting, or one not yet
        arrived). A driver without one (the real robot's, fed by an outside
        perception publisher) does not answer and the topic's message stands."""
        try:
            for r in self.session.get(self.keys.driver_perception, timeout=timeout):
                if r.ok is not None and (replace or self.perception_msg is None):
                    msg = decode_reply(r.ok.payload.to_bytes())
                    msg.pop("ok", None)
                    self._set_perception(msg)
        except Exception as exc:
            log.info("no perception from the driver yet (%s)", exc)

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
