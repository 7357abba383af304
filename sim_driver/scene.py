"""The simulated world: floor, table (the support surface), the robot and one object."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from grasp_hal.robot_model.description import BASE_HEIGHT, WAM7_BH280, RobotDescription
from grasp_hal.robot_model.mjcf import OPTION, WORLD_CONAFFINITY, WORLD_CONTYPE, robot_parts
from grasp_hal.sim_driver.object_mjcf import mjcf_body
from grasp_hal.sim_driver.object_spec import ObjectSpec

#: The robot base's position in the world [m] (the robot model's base height).
ROBOT_BASE = (0.0, 0.0, BASE_HEIGHT)
OBJECT_BODY = "object"
TABLE_GEOM = "table"
#: Inactive weld between the hand and the object (sim-only payload attachment).
PAYLOAD_WELD = "payload"
#: Static obstacle shapes and the number of `size` values each takes (MuJoCo's conventions).
OBSTACLE_SIZES = {"box": 3, "sphere": 1, "capsule": 2, "cylinder": 2}


@dataclass(frozen=True)
class TableConfig:
    """The support surface: a box whose top centre is at `center` [m], tilted by
    `tilt_deg` about the x and y axes [deg]."""

    center: tuple[float, float, float] = (0.65, 0.0, 0.0)
    half_size: tuple[float, float] = (0.40, 0.60)
    thickness: float = 0.04
    tilt_deg: tuple[float, float] = (0.0, 0.0)
    friction: float = 0.6

    def __post_init__(self) -> None:
        vals = [*self.center, *self.half_size, self.thickness, *self.tilt_deg, self.friction]
        if not all(math.isfinite(v) for v in vals):
            raise ValueError(f"table: values must be finite, got {self}")
        if min(self.half_size) <= 0 or self.thickness <= 0 or self.friction <= 0:
            raise ValueError("table: half_size, thickness and friction must be > 0")
        if max(abs(t) for t in self.tilt_deg) > 20:
            raise ValueError(f"table.tilt_deg: at most 20 deg each, got {self.tilt_deg}")

    def rotation(self) -> np.ndarray:
        ax, ay = (math.radians(t) for t in self.tilt_deg)
        rx = np.array([[1, 0, 0], [0, math.cos(ax), -math.sin(ax)], [0, math.sin(ax), math.cos(ax)]])
        ry = np.array([[math.cos(ay), 0, math.sin(ay)], [0, 1, 0], [-math.sin(ay), 0, math.cos(ay)]])
        return rx @ ry

    @property
    def normal(self) -> np.ndarray:
        return self.rotation()[:, 2]

    def height_at(self, x: float, y: float) -> float:
        """Height of the table top above (x, y) [m]."""
        n = self.normal
        c = np.array(self.center)
        return float(c[2] - (n[0] * (x - c[0]) + n[1] * (y - c[1])) / n[2])


def check_obstacles(obstacles: Sequence[Mapping[str, Any]] | None) -> tuple[dict[str, Any], ...]:
    """Validate static obstacles: ``{"type": "box", "size": [...], "pos": [...]}``
    in the world frame, optionally ``"quat"`` (w, x, y, z). Raises ValueError naming the field."""
    if obstacles is None:
        return ()
    if isinstance(obstacles, (str, bytes, Mapping)) or not isinstance(obstacles, Sequence):
        raise ValueError(f"obstacles: expected a list of maps, got {obstacles!r}")
    out = []
    for i, ob in enumerate(obstacles):
        where = f"obstacles[{i}]"
        if not isinstance(ob, Mapping):
            raise ValueError(f"{where}: expected a map, got {ob!r}")
        unknown = set(ob) - {"type", "size", "pos", "quat"}
        if unknown:
            raise ValueError(f"{where}: unknown keys {sorted(unknown)}; "
                             "allowed: pos, quat, size, type")
        kind = ob.get("type", "box")
        if kind not in OBSTACLE_SIZES:
            raise ValueError(f"{where}.type: {kind!r} not one of {sorted(OBSTACLE_SIZES)}")
        vals = {}
        for key, n in (("size", OBSTACLE_SIZES[kind]), ("pos", 3), ("quat", 4)):
            if key not in ob:
                if key == "quat":
                    vals[key] = (1.0, 0.0, 0.0, 0.0)
                    continue
                raise ValueError(f"{where}: missing field {key!r}")
            v = ob[key]
            if (isinstance(v, (str, bytes)) or not isinstance(v, Sequence) or len(v) != n
                    or not all(isinstance(x, (int, float)) and not isinstance(x, bool)
                               and math.isfinite(x) for x in v)):
                raise ValueError(f"{where}.{key}: expected {n} finite numbers, got {v!r}")
            vals[key] = tuple(float(x) for x in v)
        if min(vals["size"]) <= 0:
            raise ValueError(f"{where}.size: must be > 0, got {list(vals['size'])}")
        if np.linalg.norm(vals["quat"]) < 1e-9:
            raise ValueError(f"{where}.quat: must be non-zero")
        out.append({"type": kind, **vals})
    return tuple(out)


def _mat_to_quat(r: np.ndarray) -> np.ndarray:
    import mujoco

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, r.reshape(-1))
    return q


def scene_mjcf(
    obj: ObjectSpec | None,
    table: TableConfig = TableConfig(),
    timestep: float = 0.001,
    desc: RobotDescription = WAM7_BH280,
    robot_base: tuple[float, float, float] = ROBOT_BASE,
    obstacles: Sequence[Mapping[str, Any]] | None = None,
) -> str:
    """The whole scene; the object (if any) is placed later through its free joint.

    `obstacles` are static world geoms (see `check_obstacles`). With an object, an
    inactive weld `PAYLOAD_WELD` between ``hand/base`` and the object is defined;
    the sim activates it to attach the object to the hand."""
    parts = robot_parts(desc, base_pos=robot_base)
    rot = table.rotation()
    tq = _mat_to_quat(rot)
    centre = np.array(table.center) - rot[:, 2] * table.thickness / 2
    f = lambda *v: " ".join(f"{x:.9g}" for x in v)  # noqa: E731
    obj_xml = mjcf_body(obj, OBJECT_BODY, (0.0, 0.0, 1.0), (1.0, 0.0, 0.0, 0.0)) if obj else ""
    # relpose given (identity) so that the compiler does not bind it to qpos0: it is set on attach
    weld_xml = (f'<weld name="{PAYLOAD_WELD}" body1="hand/base" body2="{OBJECT_BODY}" '
                'relpose="0 0 0 1 0 0 0" active="false"/>') if obj else ""
    obstacle_xml = "\n".join(
        f'  <geom name="obstacle{i}" type="{ob["type"]}" size="{f(*ob["size"])}" '
        f'pos="{f(*ob["pos"])}" quat="{f(*ob["quat"])}" rgba="0.8 0.2 0.2 1" condim="4" '
        f'contype="{WORLD_CONTYPE}" conaffinity="{WORLD_CONAFFINITY}"/>'
        for i, ob in enumerate(check_obstacles(obstacles))
    )
    return f"""<mujoco model="grasp_hal_scene">
<compiler angle="radian" autolimits="true"/>
{OPTION.format(timestep=timestep)}
<size memory="20M"/>
<visual><global offwidth="1280" offheight="960"/></visual>
<default>{parts.default}</default>
<asset>
  <texture name="grid" type="2d" builtin="checker" rgb1="0.3 0.35 0.4" rgb2="0.25 0.3 0.35" width="256" height="256"/>
  <material name="grid" texture="grid" texrepeat="8 8"/>
  {parts.asset}
</asset>
<worldbody>
  <light pos="0.5 -0.5 2.5" dir="0 0.2 -1" diffuse="0.8 0.8 0.8"/>
  <geom name="floor" type="plane" size="3 3 0.1" pos="0 0 -0.8" material="grid"
        contype="{WORLD_CONTYPE}" conaffinity="{WORLD_CONAFFINITY}"/>
  <geom name="{TABLE_GEOM}" type="box" size="{f(*table.half_size, table.thickness / 2)}"
        pos="{f(*centre)}" quat="{f(*tq)}" rgba="0.55 0.42 0.3 1" friction="{table.friction} 0.02 0.0005"
        condim="4" contype="{WORLD_CONTYPE}" conaffinity="{WORLD_CONAFFINITY}"/>
  <camera name="overview" pos="1.5 -1.1 0.75" xyaxes="0.6 0.8 0 -0.3 0.22 0.93"/>
  <camera name="closeup" pos="1.0 -0.45 0.35" xyaxes="0.6 0.8 0 -0.35 0.26 0.9"/>
{obstacle_xml}
{parts.body}
{obj_xml}
</worldbody>
<equality>{parts.equality}{weld_xml}</equality>
<actuator>{parts.actuator}</actuator>
<sensor>{parts.sensor}</sensor>
</mujoco>
"""
