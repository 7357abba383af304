"""A small client of the service, used by the CLI, the demo, the bench and the tests.

    with Client(connect=["tcp/127.0.0.1:7447"]) as c:
        c.reset(object="hammer", seed=0)
        reply = c.run("pick_and_place", timeout=120)

Errors: `ServiceError` (the service refused: `code`, `message`) and its
subclass `Unreachable` (nothing answered, or no answer in time).
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import msgpack
import zenoh

from grasp_hal.hal.errors import MessageError
from grasp_hal.hal.messages import StateMsg, decode_reply, decode_state
from grasp_hal.services.keys import DEFAULT_ROBOT, PROCESSES, Keys
from grasp_hal.services.zenoh_config import DEFAULT_ENDPOINT, ZenohConfig, open_session


class ServiceError(Exception):
    """The service answered with an error: `code` (machine readable) and `message`."""

    def __init__(self, code: str, message: str, body: dict[str, Any] | None = None) -> None:
        super().__init__(f"{code}: {message}")
        self.code = code
        self.message = message
        self.body = body or {"ok": False, "code": code, "message": message}


class Unreachable(ServiceError):
    """Nothing answered (the service is not running, or not on this endpoint)."""

    def __init__(self, message: str) -> None:
        super().__init__("unreachable", message)


def _decode(payload: bytes) -> dict[str, Any]:
    try:
        return decode_reply(payload)
    except MessageError:
        return {
            "ok": False,
            "code": "bad_reply",
            "message": payload[:200].decode("utf-8", "replace"),
        }


class Client:
    """A Zenoh client session with the service's requests as methods.

    Args:
        connect: endpoints of the supervisor's router.
        robot: robot id.
        config_file: optional JSON5 Zenoh config (TLS, auth).
        mode: Zenoh mode of this session (``client`` through the router).
        connect_timeout: keep retrying to reach an endpoint this long [s].
    """

    def __init__(
        self,
        connect: Sequence[str] = (DEFAULT_ENDPOINT,),
        robot: str = DEFAULT_ROBOT,
        config_file: str | None = None,
        mode: str = "client",
        connect_timeout: float = 0.0,
    ) -> None:
        self.keys = Keys(robot)
        self.zenoh = ZenohConfig(mode=mode, connect=tuple(connect), config_file=config_file)
        deadline = time.monotonic() + connect_timeout
        while True:
            try:
                self.session = open_session(self.zenoh)
                break
            except ConnectionError as exc:
                if time.monotonic() >= deadline:
                    raise Unreachable(f"{exc}; is `grasp-hal launch` running there?") from None
                time.sleep(0.1)

    def close(self) -> None:
        if not self.session.is_closed():
            self.session.close()

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --------------------------------------------------------------- queries

    def query_raw(
        self,
        key: str,
        payload: bytes | None,
        timeout: float,
        target: zenoh.QueryTarget | None = None,
    ) -> list[tuple[bool, bytes]]:
        """Every reply as (ok, payload)."""
        replies = self.session.get(
            key,
            payload=payload,
            timeout=timeout,
            target=target,
            consolidation=zenoh.ConsolidationMode.NONE,
        )
        out = []
        for r in replies:
            if r.ok is not None:
                out.append((True, r.ok.payload.to_bytes()))
            else:
                out.append((False, r.err.payload.to_bytes()))
        return out

    def query(
        self,
        key: str,
        request: dict[str, Any] | None = None,
        timeout: float = 5.0,
        as_json: bool = False,
    ) -> dict[str, Any]:
        """Send a request, return the reply map; raise ServiceError / Unreachable."""
        payload = None
        if request is not None:
            payload = (
                json.dumps(request).encode()
                if as_json
                else msgpack.packb(request, use_bin_type=True)
            )
        replies = self.query_raw(key, payload, timeout)
        if not replies:
            raise Unreachable(
                f"nothing answers {key}: is the service running (grasp-hal launch)"
                f" with robot {self.keys.robot!r} on {', '.join(self.zenoh.connect)}?"
            )
        ok, body = replies[0]
        if not ok and body == b"Timeout":
            raise Unreachable(f"{key}: no reply within {timeout:g} s")
        reply = _decode(body)
        if not ok:
            raise ServiceError(
                str(reply.get("code", "error")), str(reply.get("message", reply)), reply
            )
        return reply

    def run(
        self,
        primitive: str,
        params: dict[str, Any] | None = None,
        timeout: float = 60.0,
        cancel_on_timeout: bool = True,
        **request: Any,
    ) -> dict[str, Any]:
        """Run a primitive; the reply once it ends. A goal still running when
        `timeout` expires is cancelled (nobody would hear how it ends)."""
        body = dict(request)
        if params is not None:
            body["params"] = params
        try:
            return self.query(self.keys.primitive(primitive), body, timeout=timeout)
        except Unreachable as exc:
            if cancel_on_timeout and "no reply within" in exc.message:
                try:
                    self.query(
                        self.keys.cancel, {"reason": f"the client timed out after {timeout:g} s"}
                    )
                except ServiceError:
                    pass
            raise

    def reset(
        self,
        object: str | dict[str, Any] | None = None,
        seed: int = 0,  # noqa: A002
        perception_error: dict[str, Any] | None = None,
        timeout: float = 20.0,
        **extra: Any,
    ) -> dict[str, Any]:
        req: dict[str, Any] = {"seed": seed, **extra}
        if object is not None:
            req["object"] = object
        if perception_error is not None:
            req["perception_error"] = perception_error
        return self.query(self.keys.sim_reset, req, timeout=timeout)

    def arm(self, release: bool = False, timeout: float = 5.0) -> dict[str, Any]:
        return self.query(self.keys.arm, {"release": release} if release else {}, timeout=timeout)

    def hold(self, reason: str = "client", timeout: float = 5.0) -> dict[str, Any]:
        return self.query(self.keys.hold, {"reason": reason}, timeout=timeout)

    def estop(
        self, release: bool = False, reason: str = "client", timeout: float = 5.0
    ) -> list[dict[str, Any]]:
        """Every answer (driver and supervisor both serve `estop`); raises if none is ok."""
        req = {"release": True} if release else {"reason": reason}
        replies = self.query_raw(
            self.keys.estop, msgpack.packb(req), timeout, target=zenoh.QueryTarget.ALL
        )
        bodies = [
            {"ok": ok, **_decode(b)}
            if b != b"Timeout"
            else {"ok": False, "code": "timeout", "message": "Timeout"}
            for ok, b in replies
        ]
        if not any(b.get("ok") for b in bodies):
            raise Unreachable(f"nobody acknowledged the e-stop on {self.keys.estop}: {bodies}")
        return bodies

    def health(self, timeout: float = 5.0) -> dict[str, Any]:
        return self.query(self.keys.health, timeout=timeout)

    def driver_status(self, reset_stats: bool = False, timeout: float = 5.0) -> dict[str, Any]:
        return self.query(
            self.keys.driver_status, {"reset_stats": True} if reset_stats else {}, timeout=timeout
        )

    def controller_status(self, reset_stats: bool = False, timeout: float = 5.0) -> dict[str, Any]:
        return self.query(
            self.keys.controller_status,
            {"reset_stats": True} if reset_stats else {},
            timeout=timeout,
        )

    def cancel(self, timeout: float = 5.0) -> dict[str, Any]:
        return self.query(self.keys.cancel, timeout=timeout)

    def series(self, goal_id: str, timeout: float = 10.0) -> dict[str, Any]:
        return self.query(self.keys.series(goal_id), timeout=timeout)

    def object_pose(self, timeout: float = 5.0) -> dict[str, Any]:
        return self.query(self.keys.sim_object_pose, timeout=timeout)

    def fault(self, name: str, value: Any = True, timeout: float = 5.0) -> dict[str, Any]:
        return self.query(self.keys.sim_fault, {"name": name, "value": value}, timeout=timeout)

    # ------------------------------------------------------------- presence

    def alive(self, timeout: float = 1.0) -> set[str]:
        """The processes whose ``alive/<process>`` token is present."""
        names = set()
        for r in self.session.liveliness().get(self.keys.alive_any, timeout=timeout):
            if r.ok is not None:
                names.add(str(r.ok.key_expr).rsplit("/", 1)[-1])
        return names & set(PROCESSES)

    def wait_alive(self, processes: Sequence[str], timeout: float = 20.0) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if set(processes) <= self.alive():
                return True
            time.sleep(0.05)
        return False

    # --------------------------------------------------------------- topics

    def subscribe(self, topic: str, callback: Callable[[zenoh.Sample], None]) -> zenoh.Subscriber:
        return self.session.declare_subscriber(self.keys.topic(topic), callback)

    def wait_state(
        self, predicate: Callable[[StateMsg], bool] = lambda s: True, timeout: float = 5.0
    ) -> StateMsg:
        """The first state message for which `predicate` holds; TimeoutError otherwise."""
        found: list[StateMsg] = []
        done = threading.Event()

        def on_state(sample: zenoh.Sample) -> None:
            if done.is_set():
                return
            try:
                s = decode_state(sample.payload.to_bytes())
            except MessageError:
                return
            if predicate(s):
                found.append(s)
                done.set()

        sub = self.session.declare_subscriber(self.keys.state, on_state)
        try:
            if not done.wait(timeout):
                raise TimeoutError(f"no matching state on {self.keys.state} within {timeout:g} s")
            return found[0]
        finally:
            sub.undeclare()
