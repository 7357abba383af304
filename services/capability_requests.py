"""The driver's requests a capability of `hal.simulation` brings (sim/reset, perceive, sim/object_pose,
sim/fault, sim/video), and the refusal a driver without it gives."""

from __future__ import annotations

import math
from typing import Any

import msgpack

from grasp_hal.hal.errors import ConfigurationError
from grasp_hal.hal.hand import N_FINGERS
from grasp_hal.hal.simulation import Diagnostics, SensorFaults, SimulatedTrials, VideoRecording
from grasp_hal.services.replies import RequestError, get_bool, get_int, get_str, only_keys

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


class CapabilityRequests:
    """The capability handlers of `DriverNode` (mixed in: they use its driver, core and publishers)."""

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
        message = f"{name}: refused: the {self.config.driver.name} driver{where} {why}"

        def refuse(req: dict[str, Any]) -> dict[str, Any]:
            raise RequestError("unsupported", message)

        return refuse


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


def _finite(x: Any) -> bool:
    return not isinstance(x, bool) and isinstance(x, (int, float)) and math.isfinite(x)
