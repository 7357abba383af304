"""Recording channels in Foxglove's schemas, so Foxglove (and Rerun, through its MCAP
importer) plot and show a recorded run without a converter.

From every state: ``foxglove.JointStates`` (the seven arm joints, and the hand's
inner, distal and spread angles under the URDF's joint names, `grasp-hal model
--urdf`) and ``foxglove.FrameTransforms`` (the palm and the wrist F/T frame in the
robot base frame, from the controller's own model). From every perceived scene:
``foxglove.FrameTransforms`` of the object's perceived pose. The wrench at the
wrist stays in the state's JSON channel (Foxglove has no wrench schema).
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np

BASE_FRAME = "wam/base"
ARM_JOINTS = [f"wam/j{k}" for k in range(1, 8)]
FINGERS = ("F1", "F2", "F3")

_TIME = {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}}
_VEC = {"type": "object", "properties": {k: {"type": "number"} for k in "xyz"}}
_QUAT = {"type": "object", "properties": {k: {"type": "number"} for k in "xyzw"}}
def _obj(**props: Any) -> dict[str, Any]:
    return {"type": "object", "properties": props}


def _array(item: dict[str, Any]) -> dict[str, Any]:
    return {"type": "array", "items": item}


_NUM, _STR = {"type": "number"}, {"type": "string"}
#: JSON schemas under the names Foxglove recognises (their fields as Foxglove documents them).
SCHEMAS: dict[str, dict[str, Any]] = {
    "foxglove.JointStates": {
        "title": "foxglove.JointStates",
        **_obj(timestamp=_TIME, joints=_array(_obj(name=_STR, position=_NUM, velocity=_NUM, effort=_NUM))),
    },
    "foxglove.FrameTransforms": {
        "title": "foxglove.FrameTransforms",
        **_obj(transforms=_array(_obj(timestamp=_TIME, parent_frame_id=_STR, child_frame_id=_STR,
                                      translation=_VEC, rotation=_QUAT))),
    },
}


def schema_bytes(name: str) -> bytes:
    return json.dumps(SCHEMAS[name]).encode()


def _stamp(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def joint_states(state: dict[str, Any], ns: int) -> dict[str, Any]:
    """The state's joints as a foxglove.JointStates message."""
    arm, hand = state["arm"], state["hand"]
    joints = [{"name": n, "position": q, "velocity": v, "effort": t}
              for n, q, v, t in zip(ARM_JOINTS, arm["q"], arm["dq"], arm["tau"], strict=True)]
    for i, f in enumerate(FINGERS):
        joints.append({"name": f"hand/{f}/inner", "position": hand["inner"][i]})
        joints.append({"name": f"hand/{f}/distal", "position": hand["outer"][i]})
    joints += [{"name": "hand/F1/spread", "position": hand["spread"]},
               {"name": "hand/F2/spread", "position": hand["spread"]}]
    return {"timestamp": _stamp(ns), "joints": joints}


def _transform(ns: int, child: str, pos: Any, quat_wxyz: Any) -> dict[str, Any]:
    p, q = [float(x) for x in pos], [float(x) for x in quat_wxyz]
    return {"timestamp": _stamp(ns), "parent_frame_id": BASE_FRAME, "child_frame_id": child,
            "translation": dict(zip("xyz", p, strict=True)),
            "rotation": {"x": q[1], "y": q[2], "z": q[3], "w": q[0]}}


class PalmFrames:
    """The palm and wrist F/T frames of a state, from the robot's own model."""

    def __init__(self) -> None:
        from grasp_hal.hal.hand import HandState
        from grasp_hal.robot_model.dynamics import RobotModel

        self.model = RobotModel()
        self._hand = HandState

    def transforms(self, state: dict[str, Any], ns: int) -> dict[str, Any]:
        import mujoco

        m, d = self.model.model, self.model.data
        d.qpos[self.model.arm_q] = state["arm"]["q"]
        mujoco.mj_kinematics(m, d)
        out = []
        for child, site in (("hand/palm", self.model.palm), ("wam/ft", self.model.ft_site)):
            quat = np.zeros(4)
            mujoco.mju_mat2Quat(quat, d.site_xmat[site])
            out.append(_transform(ns, child, d.site_xpos[site], quat))
        return {"transforms": out}


def perceived_transforms(perception: dict[str, Any], ns: int) -> dict[str, Any] | None:
    """The perceived object pose of a perception message, or None if it has none."""
    p = perception.get("perceived") if isinstance(perception, dict) else None
    if not isinstance(p, dict) or "pos" not in p or "quat" not in p:
        return None
    return {"transforms": [_transform(ns, "object/perceived", p["pos"], p["quat"])]}
