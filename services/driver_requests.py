"""The driver's request dispatch: the queryables queue each request for the loop, which serves
it from the table of handlers (arm, hold, e-stop, status; a capability's, `capability_requests`)."""

from __future__ import annotations

import logging
import queue
import time
from typing import Any

import zenoh

from grasp_hal.hal.messages import Mode
from grasp_hal.services.capability_requests import CAPABILITY_REQUESTS
from grasp_hal.services.replies import (
    RequestError,
    finish,
    get_bool,
    get_str,
    looks_json,
    only_keys,
    parse_request,
    payload_of,
)

log = logging.getLogger("grasp.driver")


class DriverRequests:
    """The request callbacks and handlers of `DriverNode` (mixed in: they use its core and queue)."""

    def _on_query(self, kind: str) -> Any:
        def handler(query: zenoh.Query) -> None:
            what = kind
            try:
                request, as_json = parse_request(query, kind)
            except RequestError as exc:
                if kind != "estop":
                    finish(query, exc, looks_json(payload_of(query)))
                    return
                # a malformed e-stop request still stops the robot (fail safe)
                what, request, as_json = (
                    "estop_bad",
                    {"error": exc.message},
                    looks_json(payload_of(query)),
                )
            self.requests.put((what, query, request, as_json))
            self.wake.set()

        return handler

    def _on_estop_topic(self, sample: zenoh.Sample) -> None:
        text = sample.payload.to_bytes()[:200].decode("utf-8", "replace")
        self.requests.put(("estop_topic", None, {"reason": text}, False))
        self.wake.set()

    def _on_supervisor(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            self._supervisor_seen = True
        elif self._supervisor_seen:
            self.requests.put(
                ("parent_lost", None, {"reason": "supervisor lost (liveliness)"}, False)
            )
            self.wake.set()

    # ------------------------------------------------------------- requests

    def _handle_requests(self) -> None:
        if self._deferred:
            waiting, self._deferred = self._deferred, []
            for item in waiting:
                self._serve(*item)
        while not self.requests.empty():  # (the common case: nothing queued, no exception)
            try:
                item = self.requests.get_nowait()
            except queue.Empty:
                return
            self._serve(*item)

    def _serve(self, kind: str, query: Any, request: dict[str, Any], as_json: bool) -> None:
        if kind == "perceive" and self._look_early(request):
            self._deferred.append((kind, query, request, as_json))
            return
        t0 = time.monotonic()
        try:
            body: dict[str, Any] | RequestError = self._handle(kind, request)
        except RequestError as exc:
            body = exc
        except Exception as exc:  # a bug must not stop the loop
            log.exception("request %s failed", kind)
            body = RequestError("internal", f"{kind}: {type(exc).__name__}: {exc}")
        if query is not None:
            finish(query, body, as_json)
        if time.monotonic() - t0 > self.period:
            self._deadline = time.monotonic()  # a long request (reset) is not an overrun

    def _look_early(self, req: dict[str, Any]) -> bool:
        """Lockstep, pipelined: a look asked at state `at_seq` is taken at the state at
        which the driver first needs that state's command (the controller sends it only
        once the look is answered), whichever of the two comes first over the network."""
        core = self.core
        at = req.get("at_seq")
        if core.config.clock != "lockstep" or core.mode != Mode.ACTIVE or not isinstance(at, int):
            return False
        if isinstance(at, bool) or at < core.arm_seq:
            return False
        return core.seq < at + core.delays.delay(at)

    def _handle(self, kind: str, req: dict[str, Any]) -> dict[str, Any]:
        handler = self.handlers.get(kind)
        if handler is None:
            raise RequestError("internal", f"unknown request kind {kind!r}")
        return handler(req)

    def _build_handlers(self) -> dict[str, Any]:
        """Request kind -> its handler: the ones every driver serves, and each
        capability's (`CAPABILITY_REQUESTS`) where the driver has it, else its refusal."""
        handlers: dict[str, Any] = {
            "arm": self._arm,
            "hold": self._hold,
            "estop": self._estop,
            "estop_bad": self._estop_bad,
            "estop_topic": self._estop_topic,
            "parent_lost": self._parent_lost,
            "status": self._status,
            "perception": self._driver_perception,
        }
        served = {
            "reset": self._reset,
            "perceive": self._perceive,
            "object_pose": self._object_pose,
            "fault": self._fault,
            "video": self._video,
        }
        for kind, (_key, capability, _refused) in CAPABILITY_REQUESTS.items():
            if isinstance(self.driver, capability):
                handlers[kind] = served[kind]
            else:
                handlers[kind] = self._refusal(kind, capability)
        return handlers


    def _arm(self, req: dict[str, Any]) -> dict[str, Any]:
        only_keys(req, {"release"}, "arm")
        release = get_bool(req, "release", "arm")
        return self.core.arm(release=release, now=time.monotonic())

    def _hold(self, req: dict[str, Any]) -> dict[str, Any]:
        only_keys(req, {"reason"}, "hold")
        return self.core.hold("hold requested: " + (get_str(req, "reason", "hold") or "no reason given"))

    def _estop_bad(self, req: dict[str, Any]) -> dict[str, Any]:
        return self._estop(req, malformed=req["error"])

    def _estop(self, req: dict[str, Any], malformed: str | None = None) -> dict[str, Any]:
        core = self.core
        try:
            if malformed is not None:
                raise RequestError("bad_request", malformed)
            only_keys(req, {"release", "reason"}, "estop")
            release = get_bool(req, "release", "estop")
            reason = get_str(req, "reason", "estop") or "requested"
        except RequestError as exc:
            core.estop(f"e-stop: malformed request ({exc.message})")
            raise RequestError(
                "bad_request",
                f"{exc.message}; e-stop engaged anyway (a malformed e-stop request fails safe)",
                by="driver",
                mode="estop",
            ) from None
        if release:
            return {"by": "driver", **core.release()}
        # the state after `seq` (the next tick's) is the first one in ESTOP
        return {"by": "driver", **core.estop(f"e-stop: {reason}"), "seq": core.seq}

    def _estop_topic(self, req: dict[str, Any]) -> dict[str, Any]:
        self.core.estop(f"e-stop (topic): {req.get('reason') or 'requested'}")
        return {}

    def _parent_lost(self, req: dict[str, Any]) -> dict[str, Any]:
        self._orphaned(req["reason"])
        return {}

    def _status(self, req: dict[str, Any]) -> dict[str, Any]:
        only_keys(req, {"reset_stats"}, "status")
        if get_bool(req, "reset_stats", "status"):
            self._reset_stats()
        return self.status()

    def _driver_perception(self, req: dict[str, Any]) -> dict[str, Any]:
        only_keys(req, set(), "driver/perception")
        if self.perception is None:
            raise RequestError("no_perception", "no trial has been reset yet (sim/reset)")
        return self.perception
