"""The controller's queryables: a primitive started as a goal and answered when it ends, cancel,
series, status, and the perceived scene (the topic's, the driver's copy, a primitive's look again)."""

from __future__ import annotations

import logging
import os
import threading
import time
from typing import Any

import msgpack
import zenoh

from grasp_hal.control.engine import EngineError
from grasp_hal.control.perception import parse_perception
from grasp_hal.hal.errors import MessageError
from grasp_hal.hal.messages import Mode, decode_reply, encode_reply, unpack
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
from grasp_hal.services.stats import Percentiles

log = logging.getLogger("grasp.controller")

DRIVER_LOST = "driver lost"
SHUTDOWN = "controller shutting down"
SUPERVISOR_LOST = "supervisor lost"


class ControllerRequests:
    """The request handlers of `ControllerNode` (mixed in: they use its engine, lock and session)."""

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
