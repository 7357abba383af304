"""The simulated perception: the error model (`PerceptionError`) and the perceived
scene it draws, the object's pose, model (`perceived_spec`) and support surface."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from grasp_hal.sim_driver.objects import ObjectSpec
from grasp_hal.sim_driver.scene import ROBOT_BASE, TableConfig

#: What the perceived scene gives of the object (PerceptionError.model): "parts", each
#: part's shape and position with the shape error (and its mass unless mass_known is
#: false); "box", only the oriented
#: bounding box; "exact", the simulator's own model (every part's exact size, mass and
#: friction, a horizontal position error, the surface from the object's axes), the model
#: of the runs recorded before the imperfect one, kept for comparison.
PERCEPTION_MODELS = ("parts", "box", "exact")


@dataclass(frozen=True)
class PerceptionError:
    """Ranges of the perception error drawn at each reset (magnitudes, uniform), and what
    the perceived object model holds."""

    position_m: tuple[float, float] = (0.01, 0.02)
    orientation_deg: tuple[float, float] = (5.0, 10.0)
    #: the support surface's perceived height off by this much, either sign [m]
    surface_height_m: tuple[float, float] = (0.0, 0.005)
    #: the perceived surface normal (the table's; in the "exact" model the perceived
    #: object's up axis, already off by the orientation error) turned by this much more
    #: about a random axis across it [deg]
    surface_tilt_deg: tuple[float, float] = (0.0, 0.0)
    #: each perceived part's sizes and position coordinates off by up to this, either
    #: sign, uniform [m] (a depth camera's shape fit: millimetres)
    shape_m: float = 0.002
    #: the perceived parts carry their masses, as an object catalogue gives them (YCB
    #: publishes each object's); False: no mass, the wrist weighs the payload once lifted
    #: and the centre of mass is taken at the centre of the parts' volume
    mass_known: bool = True
    model: str = "parts"

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> PerceptionError:
        if d is None:
            return cls()
        if not isinstance(d, dict):
            raise ValueError("perception_error: expected a map")
        allowed = {"position_m", "orientation_deg", "surface_height_m", "surface_tilt_deg", "shape_m",
                   "mass_known", "model"}
        unknown = set(d) - allowed
        if unknown:
            raise ValueError(f"perception_error: unknown keys {sorted(unknown)}; allowed: {sorted(allowed)}")
        out: dict[str, Any] = {}
        limits = {"position_m": 0.1, "orientation_deg": 45.0, "surface_height_m": 0.05, "surface_tilt_deg": 20.0}
        for k, v in d.items():
            if k == "shape_m":
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 <= v <= 0.02:
                    raise ValueError(f"perception_error.shape_m: expected a number in 0..0.02 [m], got {v!r}")
                out[k] = float(v)
                continue
            if k == "mass_known":
                if not isinstance(v, bool):
                    raise ValueError(f"perception_error.mass_known: expected true or false, got {v!r}")
                out[k] = v
                continue
            if k == "model":
                if v not in PERCEPTION_MODELS:
                    raise ValueError(f"perception_error.model: {v!r}; allowed: {list(PERCEPTION_MODELS)}")
                out[k] = v
                continue
            if (not isinstance(v, (list, tuple)) or len(v) != 2
                    or not all(isinstance(x, (int, float)) and not isinstance(x, bool)
                               and math.isfinite(x) for x in v)):
                raise ValueError(f"perception_error.{k}: expected [lo, hi], two finite numbers")
            lo, hi = float(v[0]), float(v[1])
            if not 0 <= lo <= hi <= limits[k]:
                raise ValueError(f"perception_error.{k}: need 0 <= lo <= hi <= {limits[k]}, got {v}")
            out[k] = (lo, hi)
        if out.get("model") == "exact" and out.get("shape_m", 0.0) > 0:
            raise ValueError("perception_error.shape_m: the \"exact\" model has no shape error (give 0)")
        if out.get("model") == "exact" and out.get("mass_known") is False:
            raise ValueError("perception_error.mass_known: the \"exact\" model has the masses (give true or omit it)")
        if out.get("model") == "exact":  # the earlier model's defaults: no shape or surface error
            out.setdefault("shape_m", 0.0)
            out.setdefault("mass_known", True)
            out.setdefault("surface_height_m", (0.0, 0.0))
        return cls(**out)

    def to_dict(self) -> dict[str, Any]:
        """The map `from_dict` reads back."""
        return {"position_m": list(self.position_m), "orientation_deg": list(self.orientation_deg),
                "surface_height_m": list(self.surface_height_m), "surface_tilt_deg": list(self.surface_tilt_deg),
                "shape_m": self.shape_m, "mass_known": self.mass_known, "model": self.model}


def perceived_scene(rng: np.random.Generator, spec: ObjectSpec, table: TableConfig, true_p: np.ndarray,
                    true_q: np.ndarray, err: PerceptionError, up: np.ndarray | None = None) -> dict[str, Any]:
    """The perceived object (pose and model, ``spec``) and support surface.

    The "parts" and "box" models: the position off in 3D, each part's shape off by
    `shape_m`, no mass unless `mass_known`; the surface is the table's plane (its
    normal, tilted by `surface_tilt_deg`; its height under the perceived object, off
    by `surface_height_m`), not the object's axes. The "exact" model draws as the
    runs before it did, bit for bit: the normal is the true `up` (base frame) turned
    by the object's orientation error, or without `up` (a reset) the perceived
    object's up axis; the surface under the perceived object's lowest point."""
    exact = err.model == "exact"
    perceived_p, perceived_q = perturb(rng, true_p, true_q, err, vertical=not exact)
    if exact:
        if up is None:  # normal = the perceived object's up axis
            rot = np.zeros(9)
            mujoco.mju_quat2Mat(rot, perceived_q)
            normal = rot.reshape(3, 3)[:, 2]
        else:  # the error's rotation (perceived = error * true) applied to the true up
            t_inv, dq, rot = np.zeros(4), np.zeros(4), np.zeros(9)
            mujoco.mju_negQuat(t_inv, true_q)
            mujoco.mju_mulQuat(dq, perceived_q, t_inv)
            mujoco.mju_quat2Mat(rot, dq)  # (not mju_rotVecQuat: the runs of record drew it so, bit for bit)
            normal = rot.reshape(3, 3) @ np.asarray(up, float)
    else:
        normal = table.rotation()[:, 2].copy()
    dz = rng.uniform(*err.surface_height_m) * rng.choice([-1.0, 1.0])
    if err.surface_tilt_deg[1] > 0:  # drawn only when asked: other trials keep their draws
        normal = tilt(rng, normal, err.surface_tilt_deg)
    if exact:
        surface_point = perceived_p + np.array([0, 0, spec.lowest_point_z(perceived_q) + dz])
        model = spec.to_dict()
    else:  # the table's height under the perceived object (base frame: world less the base)
        x, y = float(perceived_p[0]), float(perceived_p[1])
        surface_point = np.array([x, y, table.height_at(x, y) - ROBOT_BASE[2] + dz])
        model = perceived_spec(rng, spec, err)
    return {
        "perceived": {"pos": perceived_p.tolist(), "quat": perceived_q.tolist()},
        "surface": {"point": surface_point.tolist(), "normal": normal.tolist()},
        "spec": model,
    }


def tilt(rng: np.random.Generator, normal: np.ndarray, deg: tuple[float, float]) -> np.ndarray:
    """`normal` rotated by an angle in `deg` about a random axis perpendicular to it."""
    a = rng.normal(size=3)
    axis = np.cross(normal, a)
    axis /= np.linalg.norm(axis)
    theta = math.radians(rng.uniform(*deg))
    # Rodrigues, axis perpendicular to normal
    out = normal * math.cos(theta) + np.cross(axis, normal) * math.sin(theta)
    return out / np.linalg.norm(out)


def perceived_spec(rng: np.random.Generator, spec: ObjectSpec, err: PerceptionError) -> dict[str, Any]:
    """The object model a perception system gives (the "parts" or "box" model): each
    part's type, sizes and position, sizes and coordinates off by up to `shape_m`
    (uniform, either sign; a size at least 1 mm), its orientation in the object frame;
    no mass unless `mass_known`, no friction. "box": one box, the object's bounding box
    in its own frame, off the same way."""
    m = err.shape_m

    def off(v: Any, floor: float | None = None) -> list[float]:
        out = np.asarray(v, float) + rng.uniform(-m, m, size=len(v)) if m > 0 else np.asarray(v, float)
        return (np.maximum(out, floor) if floor is not None else out).tolist()

    if err.model == "box":
        lo, hi = spec.bounding_box()
        part: dict[str, Any] = {"type": "box", "size": off((hi - lo) / 2, 0.001), "pos": off((hi + lo) / 2),
                                "euler_deg": [0.0, 0.0, 0.0]}
        if err.mass_known:
            part["mass"] = spec.total_mass
        return {"name": spec.name, "parts": [part]}
    parts = []
    for p in spec.parts:
        q: dict[str, Any] = {"type": p.type, "size": off(p.size, 0.001), "pos": off(p.pos),
                             "euler_deg": list(p.euler_deg)}
        if err.mass_known:
            q["mass"] = p.mass
        parts.append(q)
    return {"name": spec.name, "parts": parts}


def perturb(rng: np.random.Generator, p: np.ndarray, q: np.ndarray,
             err: PerceptionError, vertical: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """A perceived pose: position off by an error of magnitude in `position_m` in a
    random direction (in 3D; horizontal only without `vertical`, the "exact" model's
    draw), orientation off by a rotation of angle in `orientation_deg` about a random axis."""
    mag = rng.uniform(*err.position_m)
    if vertical:
        d = rng.normal(size=3)
        pp = p + mag * d / np.linalg.norm(d)
    else:
        ang = rng.uniform(0, 2 * math.pi)
        pp = p + mag * np.array([math.cos(ang), math.sin(ang), 0.0])
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    theta = math.radians(rng.uniform(*err.orientation_deg))
    dq = np.array([math.cos(theta / 2), *(math.sin(theta / 2) * axis)])
    qq = np.zeros(4)
    mujoco.mju_mulQuat(qq, dq, q)
    return pp, qq
