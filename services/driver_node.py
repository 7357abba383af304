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
import math
import os
import queue
import random
import sys
import threading
import time
from collections import OrderedDict, deque
from dataclasses import dataclass, field
from typing import Any

import msgpack
import numpy as np
import zenoh

from grasp_hal.hal.driver import Driver, create_driver
from grasp_hal.hal.errors import ConfigurationError, MessageError
from grasp_hal.hal.hand import N_FINGERS
from grasp_hal.hal.messages import (
    MAX_MESSAGE_BYTES,
    CommandMsg,
    Mode,
    command_from_map,
    decode_command,
    encode_state,
)
from grasp_hal.hal.simulation import Diagnostics, SensorFaults, SimulatedTrials, VideoRecording
from grasp_hal.runtime.driver_core import CLOCKS, CoreConfig, DriverCore, default_watchdog, state_every
from grasp_hal.runtime.latency import DEFAULT_COMMAND_LATENCY
from grasp_hal.runtime.safety import SafetyLimits
from grasp_hal.services.configs import node_entry, renice
from grasp_hal.services.keys import Keys
from grasp_hal.services.replies import (
    MSGPACK,
    RequestError,
    finish,
    get_bool,
    get_int,
    get_str,
    looks_json,
    only_keys,
    parse_request,
    payload_of,
)
from grasp_hal.services.stats import Percentiles
from grasp_hal.services.zenoh_config import DEFAULT_ENDPOINT, ZenohConfig, open_session

log = logging.getLogger("grasp.driver")

EXIT_CONFIG = 2
EXIT_DRIVER = 3
#: Commands kept for the loop to decode between two ticks (normally one).
MAX_PENDING = 32
#: Commands remembered by seq (duplicates, and what lockstep waits for).
RECENT = 64
#: sim/fault faults whose value is a finger index.
FINGER_FAULTS = ("strain_saturated", "finger_stuck")
#: The requests a driver capability (`hal.simulation`) brings: kind -> (the `Keys`
#: attribute of its key, the protocol the driver must implement, whether a driver
#: without it refuses the request rather than leaving it unanswered).
CAPABILITY_REQUESTS: dict[str, tuple[str, type, bool]] = {
    "reset": ("sim_reset", SimulatedTrials, True),
    "object_pose": ("sim_object_pose", SimulatedTrials, True),
    "perceive": ("perceive", SimulatedTrials, False),
    "fault": ("sim_fault", SensorFaults, True),
    "video": ("sim_video", VideoRecording, True),
}
#: What each capability is, for a refusal.
CAPABILITY_NAMES: dict[type, str] = {
    SimulatedTrials: "simulated trials",
    SensorFaults: "sensor fault injection",
    VideoRecording: "offscreen video of its world",
}


@dataclass(frozen=True)
class DriverNodeConfig:
    """Config of the driver process.

    Attributes:
        robot: robot id (the ``grasp/<robot>/`` prefix).
        driver: registered HAL driver name (``sim``, ``barrett``).
        driver_config: keyword config of the driver (e.g. the sim's ``object``).
        clock: ``realtime`` (wall-clock ticks) or ``lockstep`` (wait for each command).
        watchdog_ms: longest time without a fresh command while ACTIVE [ms]; None: 10 ms
            at the driver's rate, plus the controller's extra periods when it runs slower
            (`runtime.driver_core.default_watchdog`).
        controller_rate: the controller's rate [Hz], a whole fraction of the driver's
            (the driver publishes a state every that many periods and its joint servo
            carries the arm between the commands); None: the driver's rate.
        lockstep_wait_s: longest wait for the command answering a state (lockstep) [s].
        lockstep_resend_s: re-publish the state after this long without its command
            (lockstep; a state or command dropped under load would stall the pair) [s].
        command_latency: simulated command latency [s] (`services.latency`); None: the
            sim's default, one period; a real robot's driver takes none (its latency is real).
        latency_jitter: probability that a simulated command acts one period later still.
        force_limit_n: wrist force magnitude that forces HOLD [N].
        position_tolerance: joint range overshoot that forces HOLD [rad].
        supervised: HOLD, then exit, when the parent supervisor disappears.
        orphan_grace_s: time in HOLD before exiting once orphaned [s].
        nice: scheduling priority change at start (negative: more CPU; needs privileges).
        zenoh: how to join the network.
    """

    robot: str = "wam0"
    driver: str = "sim"
    driver_config: dict[str, Any] = field(default_factory=dict)
    clock: str = "realtime"
    watchdog_ms: float | None = None
    controller_rate: float | None = None
    lockstep_wait_s: float = 2.0
    lockstep_resend_s: float = 0.05
    command_latency: float | None = None
    latency_jitter: float = 0.0
    force_limit_n: float = 80.0
    position_tolerance: float = 0.05
    supervised: bool = False
    orphan_grace_s: float = 1.0
    nice: int = 0
    zenoh: ZenohConfig = field(
        default_factory=lambda: ZenohConfig(
            mode="peer", listen=("tcp/127.0.0.1:0",), connect=(DEFAULT_ENDPOINT,)
        )
    )

    def __post_init__(self) -> None:
        Keys(self.robot)
        if self.clock not in CLOCKS:
            raise ValueError(f"clock: {self.clock!r} is not one of {list(CLOCKS)}")
        if not isinstance(self.driver_config, dict):
            raise ValueError("driver_config: expected a map of the driver's keyword arguments")
        for name, lo, hi in (
            ("lockstep_wait_s", 0.001, 60.0),
            ("lockstep_resend_s", 0.001, 60.0),
            ("force_limit_n", 1.0, 10_000.0),
            ("position_tolerance", 0.0, 1.0),
            ("orphan_grace_s", 0.0, 60.0),
            ("latency_jitter", 0.0, 0.99),
        ):
            v = getattr(self, name)
            if (
                isinstance(v, bool)
                or not isinstance(v, (int, float))
                or not math.isfinite(v)
                or not lo <= v <= hi
            ):
                raise ValueError(f"{name}: expected a number in [{lo}, {hi}], got {v!r}")
        for name, lo, hi in (("watchdog_ms", 1.0, 10_000.0), ("controller_rate", 1.0, 10_000.0)):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))
                                  or not math.isfinite(v) or not lo <= v <= hi):
                raise ValueError(f"{name}: expected a number in [{lo}, {hi}] (or null), got {v!r}")
        lat = self.command_latency
        if lat is not None and (
            isinstance(lat, bool) or not isinstance(lat, (int, float)) or not math.isfinite(lat) or lat < 0
        ):
            raise ValueError(f"command_latency: expected a number of seconds >= 0 (or null), got {lat!r}")


class DriverNode:
    """The loop and the Zenoh side of one driver."""

    def __init__(self, config: DriverNodeConfig, driver: Driver, stop: threading.Event) -> None:
        self.config = config
        self.keys = Keys(config.robot)
        self.driver = driver
        self.stop = stop
        self.period = float(driver.control_period)
        limits = SafetyLimits(
            force_limit=config.force_limit_n, position_tolerance=config.position_tolerance
        )
        try:
            every = state_every(config.controller_rate, self.period)
        except ValueError as exc:
            raise ConfigurationError(str(exc)) from None
        self.core = DriverCore(
            driver,
            CoreConfig(
                clock=config.clock,
                control_period=self.period,
                watchdog=(default_watchdog(self.period, every) if config.watchdog_ms is None
                          else config.watchdog_ms / 1e3),
                state_every=every,
                limits=limits,
                command_latency=resolve_latency(config, driver),
                latency_jitter=config.latency_jitter if _simulated(driver) else 0.0,
            ),
        )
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

    # -------------------------------------------------------- zenoh callbacks

    def _on_command(self, sample: zenoh.Sample) -> None:
        self._on_command_bytes(sample.payload.to_bytes())

    def _on_command_bytes(self, raw: bytes) -> None:
        """Queue every command, decoded here: it normally arrives while the loop
        waits, so the decode is off the tick's critical path (a late one contends
        for the GIL with a tick, briefly). A flood is dropped undecoded; a bad
        command is counted by the loop, in arrival order."""
        t = time.monotonic()
        body, seq = _peek(raw)
        item: CommandMsg | MessageError | None = None
        if body is not None and len(self._pending) < MAX_PENDING:
            try:
                item = command_from_map(body)
            except MessageError as exc:
                item = exc
        with self._lock:
            if len(self._pending) >= MAX_PENDING:  # a flood: drop without decoding
                self.dropped += 1
                self.last_drop = f"command flood: more than {MAX_PENDING} commands in one tick"
                return
            if seq is None:
                self._pending.append(raw)  # decoded by the loop for its error message
                return
            self.received += 1
            if seq > self._published:
                self.future += 1  # answers a state never published: a rogue or confused sender
                self.last_drop = (
                    f"command.seq {seq} answers no published state (last {self._published})"
                )
                return
            prev = self._recent.get(seq)
            if prev == raw:
                self.duplicates += 1  # the controller answering a re-sent state again: not a second writer
                return
            if prev is None:
                self._recent[seq] = raw
                if len(self._recent) > RECENT:
                    self._recent.popitem(last=False)
            if seq > self._newest_seq:
                self._newest_seq = seq
                i = seq % self._ring
                if self._pub_seq[i] == seq:
                    self.latency.add(t - self._pub_t[i])
            self._pending.append(raw if item is None else item)
        self.wake.set()

    def _take_commands(self) -> list[CommandMsg]:
        """The valid commands received since the last tick, by seq; a bad one is dropped
        and counted, never applied. One older than the command applied last is
        superseded; a second one for the same state (two writers) replaces the first
        while it waits to be due."""
        with self._lock:
            pending, self._pending = self._pending, []
        taken: dict[int, CommandMsg] = {}
        for item in pending:
            if isinstance(item, bytes):
                try:
                    item = decode_command(item)
                except MessageError as exc:
                    item = exc
            if isinstance(item, MessageError):
                self._count_drop(item)
                continue
            cmd = item
            if cmd.seq < self.core.cmd_seq:
                self.superseded += 1  # older than the one applied: it can never act
                continue
            if cmd.seq in taken or cmd.seq == self.core.cmd_seq or self.core.holds(cmd.seq):
                self.conflicts += 1  # two valid commands for one state: two writers
                if cmd.seq == self.core.cmd_seq:
                    continue  # the first one already acted
            taken[cmd.seq] = cmd
        return [taken[k] for k in sorted(taken)]

    def _count_drop(self, exc: Exception) -> None:
        self.dropped += 1
        self.last_drop = str(exc)
        if self.dropped <= 5 or self.dropped % 1000 == 0:
            log.warning("command dropped (%d so far): %s", self.dropped, exc)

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
        if self.config.clock != "lockstep" or core.mode != Mode.ACTIVE or not isinstance(at, int):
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

    def _refusal(self, kind: str, capability: type) -> Any:
        """The handler of a request the driver has no capability for: a clear refusal."""
        key = getattr(self.keys, CAPABILITY_REQUESTS[kind][0])
        name = key.removeprefix(self.keys.prefix + "/")
        where = ""
        if isinstance(self.driver, Diagnostics):
            bus = self.driver.diagnostics().get("bus")
            where = f" on {bus}" if bus else ""
        if isinstance(self.driver, SimulatedTrials):
            why = f"has no {CAPABILITY_NAMES[capability]}"
        else:
            why = ("drives a real robot: it has no simulated world (trials, truth, faults, video); "
                   "for those launch --driver sim, or --driver barrett --bus emulator")
        message = f"{name}: refused: the {self.config.driver} driver{where} {why}"

        def refuse(req: dict[str, Any]) -> dict[str, Any]:
            raise RequestError("unsupported", message)

        return refuse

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

    def _perceive(self, req: dict[str, Any]) -> dict[str, Any]:
        # served between ticks: the look is of the newest state (core.seq). A controller
        # asks at the state it is answering and, in lockstep, sends that state's command
        # only after the answer: the driver looks at the state that needs the command
        # (`_look_early` holds an early query until then)
        core = self.core
        only_keys(req, {"at_seq"}, "perceive")
        at = get_int(req, "at_seq", "perceive", max(core.seq, 0))
        try:
            scene = self.driver.perceive()
        except ConfigurationError as exc:
            raise RequestError("no_perception", str(exc)) from None
        self.perception = scene
        self.perception_pub.put(msgpack.packb(scene, use_bin_type=True))
        return {**scene, "seq": core.seq, "late_ticks": max(0, core.seq - at)}

    def _object_pose(self, req: dict[str, Any]) -> dict[str, Any]:
        only_keys(req, set(), "sim/object_pose")
        try:
            pos, quat = self.driver.object_pose()
        except ConfigurationError as exc:
            raise RequestError("no_object", str(exc)) from None
        # the trial's record (clearance, lift-off, rest, looks), for scoring
        return {"pos": pos, "quat": quat, "frame": "robot base (DH frame 0)",
                "truth": self.driver.trial_truth()}

    def _video(self, req: dict[str, Any]) -> dict[str, Any]:
        only_keys(req, {"path", "fps", "stop"}, "sim/video")
        if get_bool(req, "stop", "sim/video"):
            return {"frames": self.driver.stop_video()}
        path = get_str(req, "path", "sim/video")
        if not path or not path.lower().endswith((".mp4", ".gif")):
            raise RequestError("bad_request", "sim/video.path: expected a file name ending .mp4 or .gif")
        fps = get_int(req, "fps", "sim/video", 30)
        if not 1 <= fps <= 60:
            raise RequestError("bad_request", f"sim/video.fps: {fps} outside 1..60")
        try:
            self.driver.start_video(path, fps=fps)
        except Exception as exc:  # no EGL, no ffmpeg: say so, keep running
            raise RequestError("unsupported", f"sim/video: cannot render ({type(exc).__name__}: {exc})") from None
        return {"path": path, "fps": fps}

    def _reset(self, req: dict[str, Any]) -> dict[str, Any]:
        only_keys(req, {"object", "seed", "perception_error", "position", "yaw"}, "sim/reset")
        kwargs: dict[str, Any] = {"seed": get_int(req, "seed", "sim/reset", 0)}
        if "object" in req:
            if not isinstance(req["object"], (str, dict)):
                raise RequestError(
                    "bad_request", "sim/reset.object: expected a library name or a spec map"
                )
            kwargs["object"] = req["object"]
        if "perception_error" in req:
            if req["perception_error"] is not None and not isinstance(
                req["perception_error"], dict
            ):
                raise RequestError("bad_request", "sim/reset.perception_error: expected a map")
            kwargs["perception_error"] = req["perception_error"]
        if "position" in req:
            p = req["position"]
            if not (isinstance(p, list) and len(p) == 2 and all(_finite(x) for x in p)):
                raise RequestError(
                    "bad_request", "sim/reset.position: expected [x, y], finite numbers [m]"
                )
            kwargs["position"] = (float(p[0]), float(p[1]))
        if "yaw" in req:
            if not _finite(req["yaw"]):
                raise RequestError("bad_request", "sim/reset.yaw: expected a finite number [rad]")
            kwargs["yaw"] = float(req["yaw"])
        trial = self.core.reset_trial(**kwargs)
        self.perception = {k: trial[k] for k in ("perceived", "surface", "spec", "object")}
        self.perception["frame"] = trial.get("frame", "")
        self.perception_pub.put(msgpack.packb(self.perception, use_bin_type=True))
        return {**trial, "mode": self.core.mode.value}

    def _fault(self, req: dict[str, Any]) -> dict[str, Any]:
        only_keys(req, {"name", "value"}, "sim/fault")
        fn = self.driver.inject_fault
        name = get_str(req, "name", "sim/fault")
        value = req.get("value", True)
        if value is not None and (isinstance(value, float) or not isinstance(value, (bool, int))):
            raise RequestError(
                "bad_request", "sim/fault.value: expected true, a finger index or null"
            )
        # a finger index out of range would fault the sim at its next cycle, and a
        # flag fault set with 0 would still be on: refuse both here
        if value is not None and name in FINGER_FAULTS:
            if isinstance(value, bool) or not 0 <= value < N_FINGERS:
                raise RequestError(
                    "bad_request",
                    f"sim/fault.value: {name} takes a finger index 0..{N_FINGERS - 1}, got {value!r}",
                )
        elif value is not None and value is not True:
            raise RequestError("bad_request", f"sim/fault.value: {name} takes true or null")
        try:
            fn(name, value)
        except ValueError as exc:
            raise RequestError("bad_request", str(exc)) from None
        return {"fault": name, "value": value}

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
            self.config.driver,
            self.config.robot,
            self.config.clock,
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
        lockstep = self.config.clock == "lockstep" and self.core.mode == Mode.ACTIVE
        now = time.monotonic()
        if lockstep:
            until = now + self.config.lockstep_wait_s
            resend_at = now + self.config.lockstep_resend_s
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
                    resend_at = now + self.config.lockstep_resend_s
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
            "driver": self.config.driver,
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


class CommandFaults:
    """TEST-ONLY transport faults on the incoming commands, before the loop sees them.

    Off unless the environment asks for it (the supervisor passes its own
    environment to its children):

    - ``GRASP_HAL_FAULT_COMMAND_DROP=P``: drop each command with probability P (0..1);
    - ``GRASP_HAL_FAULT_COMMAND_DELAY_MS=MS``: deliver each one MS later (0..1000);
    - ``GRASP_HAL_FAULT_COMMAND_DELAY_RAMP_MS=R``: and R ms later still per second
      since the first command (a queue building up: every command comes one
      tick after the previous, each a little older);
    - ``GRASP_HAL_FAULT_SEED=N``: seed of the drops (default 0).

    Reliability tests use it to check that late commands are never applied
    and that the watchdog holds (tests/reliability, RELIABILITY.md). Never set
    it on a real robot.
    """

    def __init__(
        self, drop: float = 0.0, delay_ms: float = 0.0, seed: int = 0, ramp_ms: float = 0.0
    ) -> None:
        if not (math.isfinite(drop) and 0.0 <= drop <= 1.0):
            raise ValueError(f"GRASP_HAL_FAULT_COMMAND_DROP: expected 0..1, got {drop!r}")
        for name, v in (("DELAY_MS", delay_ms), ("DELAY_RAMP_MS", ramp_ms)):
            if not (math.isfinite(v) and 0.0 <= v <= 1000.0):
                raise ValueError(f"GRASP_HAL_FAULT_COMMAND_{name}: expected 0..1000, got {v!r}")
        self.drop, self.delay, self.ramp = drop, delay_ms / 1e3, ramp_ms / 1e3
        self._t0: float | None = None
        self.rng = random.Random(seed)
        self.seen = self.dropped = self.delayed = 0
        self._queue: deque[tuple[float, bytes]] = deque()
        self._ready = threading.Condition()

    @classmethod
    def from_env(cls, env: Any = None) -> CommandFaults | None:
        env = os.environ if env is None else env
        drop = env.get("GRASP_HAL_FAULT_COMMAND_DROP", "")
        delay = env.get("GRASP_HAL_FAULT_COMMAND_DELAY_MS", "")
        ramp = env.get("GRASP_HAL_FAULT_COMMAND_DELAY_RAMP_MS", "")
        if not drop and not delay and not ramp:
            return None
        seed = int(env.get("GRASP_HAL_FAULT_SEED", "0"))
        return cls(float(drop or 0), float(delay or 0), seed, float(ramp or 0))

    def describe(self) -> str:
        return (
            f"drop {self.drop:g}, delay {self.delay * 1e3:g} ms"
            + (f" + {self.ramp * 1e3:g} ms/s" if self.ramp else "")
        )

    def _delay_now(self, now: float) -> float:
        if self._t0 is None:
            self._t0 = now
        return self.delay + self.ramp * (now - self._t0)

    def status(self) -> dict[str, Any]:
        return {
            "drop": self.drop,
            "delay_ms": self.delay * 1e3,
            "ramp_ms_per_s": self.ramp * 1e3,
            "delay_now_ms": 0.0 if self._t0 is None else self._delay_now(time.monotonic()) * 1e3,
            "seen": self.seen,
            "dropped": self.dropped,
            "delayed": self.delayed,
        }

    def wrap(self, deliver: Any) -> Any:
        late = self.delay > 0 or self.ramp > 0
        if late:
            threading.Thread(target=self._deliver_late, args=(deliver,), daemon=True).start()

        def on_sample(sample: zenoh.Sample) -> None:
            self.seen += 1
            if self.drop and self.rng.random() < self.drop:
                self.dropped += 1
                return
            raw = sample.payload.to_bytes()
            if not late:
                deliver(raw)
                return
            now = time.monotonic()
            with self._ready:
                self._queue.append((now + self._delay_now(now), raw))
                self._ready.notify()

        return on_sample

    def _deliver_late(self, deliver: Any) -> None:
        while True:
            with self._ready:
                while not self._queue:
                    self._ready.wait()
                due, raw = self._queue[0]
                wait = due - time.monotonic()
                if wait > 0:
                    self._ready.wait(wait)
                    continue
                self._queue.popleft()
            self.delayed += 1
            deliver(raw)


def _peek(raw: bytes) -> tuple[dict[str, Any] | None, int | None]:
    """A command's map as `hal.messages.unpack` gives it, and its ``seq``, without
    checking the rest; (None, None) when there is no such map or no valid seq."""
    if len(raw) > MAX_MESSAGE_BYTES:
        return None, None
    try:
        d = msgpack.unpackb(raw, raw=False, strict_map_key=True)
    except Exception:
        return None, None
    seq = d.get("seq") if isinstance(d, dict) else None
    if isinstance(seq, bool) or not isinstance(seq, int) or seq < 0:
        return None, None
    return d, seq


def _finite(x: Any) -> bool:
    return not isinstance(x, bool) and isinstance(x, (int, float)) and math.isfinite(x)


# -------------------------------------------------------------------- main


def _simulated(driver: Driver) -> bool:
    """A simulated driver (it runs trials): the latency it models is ours to choose."""
    return isinstance(driver, SimulatedTrials)


def resolve_latency(config: DriverNodeConfig, driver: Driver) -> float:
    """The command latency to model [s]: the configured one or the sim's default; none
    for a real robot (refused if asked for: its latency is the real one)."""
    if not _simulated(driver):
        if config.command_latency or config.latency_jitter:
            raise ConfigurationError(
                f"command_latency / latency_jitter: the {config.driver} driver's latency is real; "
                "only a simulated driver models one (leave them unset)"
            )
        return 0.0
    return DEFAULT_COMMAND_LATENCY if config.command_latency is None else float(config.command_latency)


def build_driver(config: DriverNodeConfig) -> Driver:
    """Create and configure the driver, or raise ConfigurationError with a clear message."""
    try:
        driver = create_driver(config.driver, **config.driver_config)
    except ImportError as exc:
        raise ConfigurationError(
            f"driver {config.driver!r}: its module cannot be imported ({exc}); "
            "is the package installed (pip install -e .)?"
        ) from None
    except TypeError as exc:
        raise ConfigurationError(f"driver {config.driver!r}: bad driver_config ({exc})") from None
    driver.configure()
    return driver


#: GIL hand-over interval [s]: short, so a callback thread waits little for the loop.
SWITCH_INTERVAL = 0.0005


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
