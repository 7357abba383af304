"""One trial: reset the sim with a seeded random object pose and perception
error, run the sequence by a remote query, score it from the truth."""

from __future__ import annotations

import hashlib
import math
import time
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

#: The transport offset of pick_and_place's default: a placed object moved by this.
DEFAULT_OFFSET = (0.0, 0.12, 0.0)
PLACE_TOLERANCE_M = 0.05  # object within this of the place target commanded
REST_TOLERANCE_M = 0.02  # the final-pose rule's: back within this of its start height
#: lifted clear: the object's lowest point this far over the table at some time (the sim
#: driver samples it every 20 ms; a drag or a tip-over stays under it)
LIFT_CLEARANCE_M = 0.03
#: at rest on the table at the end: its lowest point within this of the table [m]...
ON_TABLE_M = 0.005
#: ...and moving slower than these [m/s, rad/s] (a rolling Maglite is not put down)
REST_SPEED_MPS = 0.01
REST_SPIN_RADPS = 0.1


@dataclass(frozen=True)
class TrialSpec:
    object: str | dict[str, Any]
    name: str
    index: int
    seed: int
    perception_error: dict[str, Any]
    baseline: bool = False
    video: str | None = None  # render this trial offscreen into this file
    params: dict[str, Any] | None = None  # pick_and_place's params (eval --params); not the baseline's


@dataclass
class TrialResult:
    name: str
    index: int
    seed: int
    baseline: bool
    success: bool
    stage: str
    reason: str
    claimed_success: bool
    robot: str
    max_strain: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    max_wrist_force_n: float = 0.0
    lift_height_m: float | None = None
    placement_error_m: float | None = None
    impact_speed_mps: float | None = None
    object_displacement_m: list[float] = field(default_factory=list)
    perception_error_m: float = 0.0
    perception_error_deg: float = 0.0
    sim_s: float = 0.0
    wall_s: float = 0.0
    goal_id: str = ""
    attempts: int = 1  # grasp attempts the pick and place made (PickPlaceParams.retries)
    torque_scale_min: float = 1.0  # the lowest finger-torque scale of the strain governor (1: it never acted)
    #: what the lift checked the hold by (the last attempt's): "wrist" (the payload's weight),
    #: "nothing" (an object too light to weigh: the claim is unchecked), None (no lift)
    hold_checked_by: str | None = None
    #: how each attempt of the pick and place ended ("done", or "stage: reason"), the
    #: last one the trial's own; empty for a primitive that reports no attempts
    attempt_stages: list[str] = field(default_factory=list)
    #: the truth behind the verdict: the object's highest clearance over the table [m],
    #: the place target it was scored against (base frame xy [m]), its clearance and
    #: speeds at the end
    max_clearance_m: float | None = None
    place_target: list[float] = field(default_factory=list)
    end_clearance_m: float | None = None
    end_speed_mps: float | None = None
    end_spin_radps: float | None = None
    #: the verdict of the rule before the stricter one (claimed, and the final pose only:
    #: within 5 cm of the start moved by the default offset, back within 2 cm of its height)
    success_final_pose: bool = False
    looks: int = 0  # `perceive` looks the trial took after the reset's

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


#: Run seeds below this are for development and tuning (every default was tuned on
#: seed 0); a published figure comes from a test seed, at or above it, that no
#: parameter was tuned on.
FIRST_TEST_SEED = 1000


def split_of(seed: int) -> str:
    """``development`` or ``test``: which trials a run seed's are (`FIRST_TEST_SEED`)."""
    return "test" if seed >= FIRST_TEST_SEED else "development"


def trial_seed(seed: int, name: str, index: int) -> int:
    """A seed per (run seed, object, trial): independent of which robot runs it."""
    h = hashlib.sha256(f"{seed}/{name}/{index}".encode()).digest()
    return int.from_bytes(h[:4], "little") & 0x7FFFFFFF


def _angle_deg(q1: list[float], q2: list[float]) -> float:
    d = abs(float(np.dot(q1, q2)))
    return math.degrees(2 * math.acos(min(1.0, d)))


class TrialAbandoned(Exception):
    """The evaluation is being abandoned (a second Ctrl-C): this trial's goal is not started."""


def run_trial(client: Any, spec: TrialSpec, robot: str, timeout: float = 180.0,
              abandon: Any = None) -> TrialResult:
    """Run one trial on the robot `client` talks to; `abandon` (a threading.Event),
    when set, stops it before its goal starts (`TrialAbandoned`)."""
    t0 = time.monotonic()
    trial = client.reset(object=spec.object, seed=spec.seed, perception_error=spec.perception_error)
    start = np.array(trial["true"]["pos"])
    err_m = float(np.linalg.norm(np.array(trial["perceived"]["pos"]) - start))
    err_deg = _angle_deg(trial["perceived"]["quat"], trial["true"]["quat"])
    primitive = "baseline_pick_and_place" if spec.baseline else "pick_and_place"
    if abandon is not None and abandon.is_set():
        raise TrialAbandoned(f"{spec.name} {spec.index}")
    if spec.video:
        client.query(client.keys.sim_video, {"path": spec.video}, timeout=10.0)
    try:
        reply = client.run(primitive, spec.params or {}, timeout=timeout)
    except Exception as exc:  # an error reply is a failed trial, not a crashed evaluation
        reply = {"success": False, "stage": "service", "reason": str(exc), "metrics": {}}
    finally:
        if spec.video:
            client.query(client.keys.sim_video, {"stop": True}, timeout=120.0)
    pose = client.object_pose()
    truth = pose.get("truth") or {}
    end = np.array(pose["pos"])
    moved = end - start
    offset = np.array(DEFAULT_OFFSET)
    old_err = float(np.linalg.norm(moved[:2] - offset[:2]))
    claimed = bool(reply.get("success"))
    success_final_pose = bool(claimed and old_err < PLACE_TOLERANCE_M and abs(moved[2]) < REST_TOLERANCE_M)
    target = place_target(spec, start, truth.get("liftoff_offset"))
    place_err = float(np.linalg.norm(end[:2] - target))
    clear = truth.get("max_clearance_m")
    lifted = clear is not None and clear >= LIFT_CLEARANCE_M
    end_clear, speed, spin = truth.get("clearance_m"), truth.get("speed_mps"), truth.get("spin_radps")
    at_rest = (end_clear is not None and end_clear < ON_TABLE_M and speed is not None
               and speed < REST_SPEED_MPS and spin is not None and spin < REST_SPIN_RADPS)
    if not claimed:
        stage, reason = reply.get("stage", "?"), reply.get("reason", "")
    elif not lifted:
        stage, reason = "not_lifted", (f"never lifted clear of the table: highest clearance "
                                       f"{_m(clear)} of {LIFT_CLEARANCE_M} m")
    elif place_err >= PLACE_TOLERANCE_M:
        stage, reason = "placement", f"object {place_err:.3f} m from the place target"
    elif not at_rest:
        stage, reason = "not_at_rest", (f"not at rest on the table: {_m(end_clear)} over it, "
                                        f"{_m(speed)}/s, {_m(spin, 'rad')}/s")
    else:
        stage, reason = "done", ""
    success = stage == "done"
    m = reply.get("metrics", {}) or {}
    stages = m.get("stages", {})
    return TrialResult(
        name=spec.name, index=spec.index, seed=spec.seed, baseline=spec.baseline, success=success,
        stage=stage, reason=reason, claimed_success=claimed, robot=robot,
        max_strain=[float(x) for x in m.get("max_strain_delta", [0.0, 0.0, 0.0])],
        max_wrist_force_n=float(m.get("max_wrist_force_n", 0.0)),
        lift_height_m=m.get("lift_height_m", stages.get("lift", {}).get("lift_height_m")),
        placement_error_m=place_err if claimed else None,
        impact_speed_mps=m.get("impact_speed_mps"),
        object_displacement_m=moved.tolist(), perception_error_m=err_m, perception_error_deg=err_deg,
        sim_s=float(reply.get("duration_s", 0.0)), wall_s=time.monotonic() - t0,
        goal_id=str(reply.get("goal_id", "")),
        attempts=max(1, len(m.get("attempts", []) or [None])),
        torque_scale_min=float(m.get("torque_scale_min", 1.0)),
        hold_checked_by=stages.get("lift", {}).get("hold_checked_by"),
        attempt_stages=[_attempt_stage(a) for a in m.get("attempts", []) or [] if isinstance(a, dict)],
        max_clearance_m=clear, place_target=target.tolist(), end_clearance_m=end_clear, end_speed_mps=speed,
        end_spin_radps=spin, success_final_pose=success_final_pose, looks=int(truth.get("looks", 0)),
    )


def _m(v: float | None, unit: str = "m") -> str:
    return "unknown" if v is None else f"{v:.3f} {unit}"


def place_target(spec: TrialSpec, start: np.ndarray, liftoff_offset: list[float] | None) -> np.ndarray:
    """Where the object is to be put down (base frame xy [m]): its start moved by the
    transport offset commanded (`spec.params` included), or, with a destination for the
    palm, that destination with the object where it hung from the palm when it rose
    clear (the sim's truth, `liftoff_offset`)."""
    if spec.baseline or not spec.params:
        return np.asarray(start[:2], float) + np.array(DEFAULT_OFFSET[:2])
    from grasp_hal.control.primitives.pick_place import stage_params

    tp = stage_params(spec.params)[1]["transport"]
    dest = np.array(tp.destination, float)
    if np.any(dest):
        off = np.zeros(2) if liftoff_offset is None else np.asarray(liftoff_offset, float)
        return dest[:2] + off
    return np.asarray(start[:2], float) + np.array(tp.offset[:2], float)


def _attempt_stage(a: dict) -> str:
    """One attempt's end, as pick_and_place's metrics record it."""
    stage, reason = str(a.get("stage", "?")), str(a.get("reason", "") or "")
    return f"{stage}: {reason}" if reason else stage
