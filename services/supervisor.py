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
import sys
import threading
import time
from typing import Any

import msgpack
import zenoh

from grasp_hal.hal.errors import MessageError
from grasp_hal.hal.messages import decode_reply, decode_state
from grasp_hal.services.child_processes import CHILDREN, Child, ChildProcesses, StartError
from grasp_hal.services.configs import to_json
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
from grasp_hal.services.supervisor_config import SupervisorConfig
from grasp_hal.services.zenoh_config import open_session

log = logging.getLogger("grasp.supervisor")


class Supervisor(ChildProcesses):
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
            "driver": self.config.driver.name,
            "clock": self.config.driver.core.clock,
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
