"""The supervisor: a Zenoh router, the driver and the controller as child programs.

Topology: this process's session is a Zenoh *router* listening on the launch
endpoint (default ``tcp/127.0.0.1:7447``). The driver and the controller are
*peers* that connect to it and listen on an ephemeral loopback port each, so
gossip links them directly: state and command go peer to peer, never through
the router. CLI clients and tests are *clients* of the router.

It watches the children through their liveliness tokens and exit codes: a
lost controller puts the driver in HOLD at once and is restarted; a lost
driver is reported, not restarted (the robot needs a person). It serves
``health`` and a fallback ``estop``. Children are started as fresh programs
(never forked from a process holding a session), in their own session so a
terminal's Ctrl-C reaches only the supervisor, which stops them in order.
"""

from __future__ import annotations

import json
import logging
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import msgpack
import zenoh

from grasp_hal.hal.errors import MessageError
from grasp_hal.hal.messages import decode_reply, decode_state
from grasp_hal.runtime.driver_core import CLOCKS
from grasp_hal.services.configs import to_json
from grasp_hal.services.controller_config import ControllerNodeConfig
from grasp_hal.services.driver_config import EXIT_DRIVER, DriverNodeConfig
from grasp_hal.services.keys import Keys
from grasp_hal.services.replies import (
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
from grasp_hal.services.zenoh_config import DEFAULT_ENDPOINT, ZenohConfig, local_endpoints, open_session

log = logging.getLogger("grasp.supervisor")

CHILDREN = ("driver", "controller")


class StartError(RuntimeError):
    """A child did not come up; `exit_code` is what the supervisor should exit with."""

    def __init__(self, message: str, exit_code: int = 1) -> None:
        super().__init__(message)
        self.exit_code = exit_code


@dataclass(frozen=True)
class SupervisorConfig:
    """Config of the supervisor (and, through it, of its children).

    Attributes:
        robot: robot id.
        driver: HAL driver name; driver_config: its keyword config.
        clock: ``realtime`` or ``lockstep``.
        listen: the router's endpoints (the launch endpoint).
        connect: further endpoints the router connects to (other routers).
        zenoh_config_file: JSON5 Zenoh config for every process (TLS, auth).
        child_config_files: per-child JSON5 Zenoh configs ("driver", "controller"),
            e.g. each with its own user/password behind a router with an ACL
            (`zenoh_config_file` is then the router's).
        child_mode: ``peer`` (direct driver-controller link) or ``client`` (all via the router).
        child_listen: what each peer child listens on.
        primitives: registry of the controller (``module:ATTRIBUTE``).
        watchdog_ms, controller_rate, lockstep_wait_s, lockstep_resend_s, force_limit_n,
            command_latency, latency_jitter: passed to the driver (`DriverNodeConfig`).
        start_timeout_s: time for each child to come up [s].
        max_restarts: controller restarts allowed within `restart_window_s`.
        stop_timeout_s: time a child gets to exit after SIGTERM before SIGKILL [s].
        hung_s: a child whose token is gone this long while its process lives is killed [s].
        log_level: of the children.
        nice: priority change of the children (e.g. -10 on a loaded machine; needs root).
    """

    robot: str = "wam0"
    driver: str = "sim"
    driver_config: dict[str, Any] = field(default_factory=dict)
    clock: str = "realtime"
    listen: tuple[str, ...] = (DEFAULT_ENDPOINT,)
    connect: tuple[str, ...] = ()
    zenoh_config_file: str | None = None
    child_config_files: dict[str, str] = field(default_factory=dict)
    child_mode: str = "peer"
    child_listen: tuple[str, ...] = ("tcp/127.0.0.1:0",)
    primitives: str = "grasp_hal.control.primitives:PRIMITIVES"
    watchdog_ms: float | None = None
    controller_rate: float | None = None
    lockstep_wait_s: float = 2.0
    lockstep_resend_s: float = 0.05
    command_latency: float | None = None
    latency_jitter: float = 0.0
    force_limit_n: float = 80.0
    start_timeout_s: float = 30.0
    max_restarts: int = 5
    restart_window_s: float = 60.0
    stop_timeout_s: float = 5.0
    hung_s: float = 3.0
    log_level: str = "INFO"
    nice: int = 0

    def __post_init__(self) -> None:
        Keys(self.robot)
        if self.clock not in CLOCKS:
            raise ValueError(f"clock: {self.clock!r} is not one of {list(CLOCKS)}")
        if self.child_mode not in ("peer", "client"):
            raise ValueError(f"child_mode: {self.child_mode!r} is not 'peer' or 'client'")
        if not self.listen:
            raise ValueError("listen: the supervisor needs an endpoint to listen on")
        ZenohConfig(
            mode="router",
            listen=self.listen,
            connect=self.connect,
            config_file=self.zenoh_config_file,
        )

    def zenoh(self) -> ZenohConfig:
        return ZenohConfig(
            mode="router",
            listen=self.listen,
            connect=self.connect,
            config_file=self.zenoh_config_file,
        )

    def child_zenoh(self, name: str = "") -> ZenohConfig:
        listen = self.child_listen if self.child_mode == "peer" else ()
        return ZenohConfig(
            mode=self.child_mode,
            listen=listen,
            connect=local_endpoints(self.listen),
            config_file=self.child_config_files.get(name, self.zenoh_config_file),
        )

    def driver_node(self) -> DriverNodeConfig:
        return DriverNodeConfig(
            robot=self.robot,
            driver=self.driver,
            driver_config=self.driver_config,
            clock=self.clock,
            watchdog_ms=self.watchdog_ms,
            controller_rate=self.controller_rate,
            lockstep_wait_s=self.lockstep_wait_s,
            lockstep_resend_s=self.lockstep_resend_s,
            command_latency=self.command_latency,
            latency_jitter=self.latency_jitter,
            force_limit_n=self.force_limit_n,
            supervised=True,
            nice=self.nice,
            zenoh=self.child_zenoh("driver"),
        )

    def controller_node(self) -> ControllerNodeConfig:
        dt = float(self.driver_config.get("control_period", 0.002))
        return ControllerNodeConfig(
            robot=self.robot,
            primitives=self.primitives,
            dt=dt,
            # lockstep ticks as fast as the machine allows, and no faster: on a loaded
            # machine a tick can take long; a dead driver is still seen at once through
            # its liveliness token
            driver_lost_ms=100.0 if self.clock == "realtime" else 2000.0,
            supervised=True,
            nice=self.nice,
            clock=self.clock,
            zenoh=self.child_zenoh("controller"),
        )


@dataclass
class Child:
    name: str
    argv: list[str]
    proc: subprocess.Popen[bytes] | None = None
    started: float = 0.0
    restarts: int = 0
    restart_times: list[float] = field(default_factory=list)
    exit_code: int | None = None
    alive: bool = False  # liveliness token present
    token_lost_at: float | None = None
    gave_up: bool = False

    @property
    def running(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def info(self) -> dict[str, Any]:
        return {
            "pid": self.proc.pid if self.proc else None,
            "running": self.running,
            "alive": self.alive,
            "exit_code": self.exit_code,
            "restarts": self.restarts,
            "uptime_s": round(time.monotonic() - self.started, 3) if self.running else None,
            "gave_up": self.gave_up,
        }


class Supervisor:
    """Start with `start()`, stop with `stop()`; `wait()` until a stop is asked."""

    def __init__(self, config: SupervisorConfig, abort: threading.Event | None = None) -> None:
        self.config = config
        self.keys = Keys(config.robot)
        self.stopping = threading.Event()
        self.abort = abort or threading.Event()  # set (SIGTERM) while starting: give up the start
        self.events: queue.SimpleQueue[tuple[str, str]] = queue.SimpleQueue()
        self.children = {
            "driver": Child(
                "driver", self._argv("grasp_hal.services.driver_node", to_json(config.driver_node()))
            ),
            "controller": Child(
                "controller",
                self._argv("grasp_hal.services.controller_node", to_json(config.controller_node())),
            ),
        }
        self.session: zenoh.Session | None = None
        self._state: tuple[bytes, float] | None = None
        self._started = time.monotonic()
        self._monitor: threading.Thread | None = None
        self._decl: list[Any] = []

    def _argv(self, module: str, config_json: str) -> list[str]:
        return [sys.executable, "-m", module, "--json", config_json, "--log", self.config.log_level]

    # ------------------------------------------------------------ lifecycle

    def start(self) -> None:
        """Open the router, start the driver, then the controller. Raises StartError."""
        self.session = s = open_session(self.config.zenoh())
        k = self.keys
        self._estop_pub = s.declare_publisher(k.estop)
        self._state_sub = s.declare_subscriber(k.state, zenoh.handlers.RingChannel(1))
        self._decl += [
            s.liveliness().declare_subscriber(k.alive_any, self._on_alive, history=True),
            s.declare_queryable(
                k.health, lambda q: serve(q, "health", self._health), complete=True
            ),
            # not complete: the driver's own `estop` is preferred, this one is the fallback
            s.declare_queryable(k.estop, self._on_estop, complete=False),
            s.liveliness().declare_token(k.alive("supervisor")),
        ]
        for name in CHILDREN:
            self._spawn(self.children[name])
            self._wait_up(self.children[name])
        self._wait_loop_closed()
        self._monitor = threading.Thread(target=self._watch, name="supervisor-watch", daemon=True)
        self._monitor.start()

    def _spawn(self, child: Child) -> None:
        # the children import grasp_hal as this process does (installed, or the
        # checkout on PYTHONPATH, which they inherit)
        child.proc = subprocess.Popen(child.argv, start_new_session=True)
        child.started = time.monotonic()
        child.exit_code = None
        child.token_lost_at = None
        log.info("%s started (pid %d)", child.name, child.proc.pid)

    def _wait_up(self, child: Child) -> None:
        deadline = time.monotonic() + self.config.start_timeout_s
        while not child.alive:
            assert child.proc is not None
            code = child.proc.poll()
            if code is not None:
                child.exit_code = code
                raise StartError(
                    f"{child.name} exited with code {code} while starting",
                    EXIT_DRIVER if code == EXIT_DRIVER else 1,
                )
            if self.abort.is_set():
                raise StartError("stopped while starting", 0)
            if time.monotonic() > deadline or self.stopping.is_set():
                raise StartError(
                    f"{child.name} did not come up within {self.config.start_timeout_s:g} s"
                )
            time.sleep(0.02)

    def _wait_loop_closed(self) -> None:
        """Ready only once the driver receives the controller's commands: the peers
        have met, so nothing published from now on is lost for want of a link."""
        assert self.session is not None
        deadline = time.monotonic() + self.config.start_timeout_s
        while time.monotonic() < deadline and not self.stopping.is_set():
            if self.abort.is_set():
                raise StartError("stopped while starting", 0)
            for r in self.session.get(
                self.keys.driver_status, payload=msgpack.packb({}), timeout=1.0
            ):
                if (
                    r.ok is not None
                    and decode_reply(r.ok.payload.to_bytes()).get("received", 0) > 0
                ):
                    return
            for child in self.children.values():
                if child.proc is not None and child.proc.poll() is not None:
                    raise StartError(
                        f"{child.name} exited with code {child.proc.returncode} while starting"
                    )
            time.sleep(0.05)
        raise StartError(f"the driver received no command within {self.config.start_timeout_s:g} s")

    def stop(self) -> None:
        """Stop the controller, then the driver (SIGTERM, wait, SIGKILL); close the session."""
        self.stopping.set()
        if self._monitor is not None:
            self._monitor.join(timeout=2.0)
        if self.session is not None and self.children["driver"].running:
            self._hold_driver("supervisor stopping")  # before the controller goes
        for name in ("controller", "driver"):
            self._terminate(self.children[name])
        if self.session is not None and not self.session.is_closed():
            self._decl.clear()
            self.session.close()

    def _terminate(self, child: Child) -> None:
        p = child.proc
        if p is None:
            return
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
            try:
                p.wait(self.config.stop_timeout_s)
            except subprocess.TimeoutExpired:
                log.error(
                    "%s did not stop within %.0f s: killing it",
                    child.name,
                    self.config.stop_timeout_s,
                )
                p.kill()
                p.wait(5.0)
        child.exit_code = p.returncode
        log.info("%s stopped (exit %s)", child.name, p.returncode)

    # ------------------------------------------------------------- watching

    def _on_alive(self, sample: zenoh.Sample) -> None:
        name = str(sample.key_expr).rsplit("/", 1)[-1]
        child = self.children.get(name)
        if child is None:
            return
        if sample.kind == zenoh.SampleKind.PUT:
            child.alive, child.token_lost_at = True, None
        else:
            child.alive, child.token_lost_at = False, time.monotonic()
            self.events.put(("lost", name))

    def _watch(self) -> None:
        while not self.stopping.wait(0.02):
            self._poll_state()
            while True:
                try:
                    kind, name = self.events.get_nowait()
                except queue.Empty:
                    break
                if kind != "lost" or self.stopping.is_set():
                    continue
                child = self.children[name]
                if self._token_present(name):  # another token of that name (a restart) lives
                    child.alive, child.token_lost_at = True, None
                elif name == "controller":
                    self._hold_driver("controller lost")
            for child in self.children.values():
                self._check(child)

    def _check(self, child: Child) -> None:
        p = child.proc
        if p is None or child.gave_up or self.stopping.is_set():
            return
        code = p.poll()
        if code is None:
            if (
                child.token_lost_at is not None
                and time.monotonic() - child.token_lost_at > self.config.hung_s
            ):
                log.error(
                    "%s lost its token %.1f s ago but runs: killing it",
                    child.name,
                    self.config.hung_s,
                )
                p.kill()
            return
        if child.exit_code is None:
            child.exit_code = code
            log.error("%s exited with code %s", child.name, code)
        if child.name == "controller":
            self._hold_driver("controller exited")
            self._restart(child)
        elif child.name == "driver":
            if code == EXIT_DRIVER:  # could not configure (no bus): restarting would not help
                child.gave_up = True
                log.error("driver cannot configure its hardware: not restarting it")
            else:  # a fresh driver comes up IDLE: nothing moves until a re-arm
                self._restart(child)

    def _restart(self, child: Child) -> None:
        now = time.monotonic()
        child.restart_times = [
            t for t in child.restart_times if now - t < self.config.restart_window_s
        ]
        if len(child.restart_times) >= self.config.max_restarts:
            child.gave_up = True
            log.error(
                "%s: %d restarts within %.0f s: giving up",
                child.name,
                len(child.restart_times),
                self.config.restart_window_s,
            )
            return
        child.restart_times.append(now)
        child.restarts += 1
        child.alive = False
        self._spawn(child)

    def _token_present(self, name: str) -> bool:
        assert self.session is not None
        try:
            replies = self.session.liveliness().get(self.keys.alive(name), timeout=0.5)
            return any(r.ok is not None for r in replies)
        except Exception:
            return False

    def _hold_driver(self, reason: str) -> None:
        assert self.session is not None
        try:
            for r in self.session.get(
                self.keys.hold, payload=msgpack.packb({"reason": reason}), timeout=1.0
            ):
                if r.ok is None:
                    log.warning("hold request refused: %s", r.err.payload.to_bytes()[:200])
        except Exception as exc:
            log.error("hold request failed: %s", exc)

    def _poll_state(self) -> None:
        sample = self._state_sub.try_recv()
        if sample is not None:
            self._state = (sample.payload.to_bytes(), time.monotonic())

    # ------------------------------------------------------------ queryables

    def _health(self, req: dict[str, Any]) -> dict[str, Any]:
        only_keys(req, set(), "health")
        body: dict[str, Any] = {
            "robot": self.config.robot,
            "driver": self.config.driver,
            "clock": self.config.clock,
            "endpoints": list(self.config.listen),
            "uptime_s": round(time.monotonic() - self._started, 3),
            "processes": {
                "supervisor": {"pid": os.getpid(), "running": True, "alive": True},
                **{n: c.info() for n, c in self.children.items()},
            },
            "driver_mode": None,
            "driver_reason": None,
            "state_seq": None,
            "state_age_s": None,
        }
        if self._state is not None:
            payload, at = self._state
            try:
                st = decode_state(payload)
                body.update(
                    driver_mode=st.mode.value,
                    driver_reason=st.reason,
                    state_seq=st.seq,
                    state_age_s=round(time.monotonic() - at, 3),
                )
            except MessageError as exc:
                body["driver_reason"] = f"undecodable state: {exc}"
        return body

    def _on_estop(self, query: zenoh.Query) -> None:
        as_json = looks_json(payload_of(query))
        try:
            req, as_json = parse_request(query, "estop")
            only_keys(req, {"release", "reason"}, "estop")
            release = get_bool(req, "release", "estop")
            reason = get_str(req, "reason", "estop") or "requested"
        except RequestError as exc:  # a malformed e-stop request still stops (fail safe)
            self._estop_pub.put(f"via supervisor: malformed request ({exc.message})")
            finish(
                query,
                RequestError(
                    "bad_request",
                    f"{exc.message}; e-stop sent anyway (a malformed e-stop request fails safe)",
                    by="supervisor",
                ),
                as_json,
            )
            return
        if release:
            body = {"by": "supervisor", "note": "an e-stop is released by the driver only"}
        else:
            self._estop_pub.put(f"via supervisor: {reason}")
            body = {"by": "supervisor", "estop": "sent to the driver (topic)"}
        finish(query, body, as_json)


# ----------------------------------------------------------------------- main


def main(config: SupervisorConfig, stop: threading.Event | None = None, ready: Any = None) -> int:
    """Run until `stop` is set (SIGINT/SIGTERM in `entry`); 0 on a clean stop."""
    stop = stop or threading.Event()
    sup = Supervisor(config, abort=stop)
    try:
        try:
            sup.start()
        except StartError as exc:
            log.error("%s", exc)
            print(f"grasp-hal launch: {exc}", file=sys.stderr, flush=True)
            return exc.exit_code
        except ConnectionError as exc:
            print(f"grasp-hal launch: {exc}", file=sys.stderr, flush=True)
            return 2
        info = {
            "event": "ready",
            "robot": config.robot,
            "endpoints": list(config.listen),
            "pids": {n: c.proc.pid for n, c in sup.children.items() if c.proc},
            "supervisor": os.getpid(),
        }
        if ready is not None:
            ready(info)
        else:
            print(json.dumps(info), flush=True)
        while not stop.wait(0.1):
            pass
        return 0
    finally:
        sup.stop()
        log.info("supervisor stopped")
