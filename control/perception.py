"""The perceived scene a primitive works from: object pose (with the
perception system's error), the object's shape, and the support surface.

All in the robot base frame (DH frame 0). The controller never sees the
true pose: this is what a camera would give it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from grasp_hal.robot_model.rotations import normalized_quat_to_mat


def _vec(v: Any, n: int, name: str) -> np.ndarray:
    if not isinstance(v, (list, tuple)) or len(v) != n:
        raise ValueError(f"{name}: expected a list of {n} numbers")
    out = []
    for i, x in enumerate(v):
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            raise ValueError(f"{name}[{i}]: expected a finite number, got {x!r}")
        out.append(float(x))
    return np.array(out)


def parse_perception(msg: dict[str, Any]) -> dict[str, Any]:
    """Check a perceived scene: {"perceived": {"pos", "quat"}, "surface": {"point", "normal"},
    "spec": object spec (optional, for its bounding shape), "object": name}."""
    if not isinstance(msg, dict):
        raise ValueError("perceived: expected a map")
    p = msg.get("perceived")
    if not isinstance(p, dict):
        raise ValueError("perceived: expected {\"pos\": [x, y, z], \"quat\": [w, x, y, z]}")
    pos = _vec(p.get("pos"), 3, "perceived.pos")
    quat = _vec(p.get("quat"), 4, "perceived.quat")
    if np.linalg.norm(quat) < 1e-6:
        raise ValueError("perceived.quat: must not be zero")
    if np.linalg.norm(pos) > 2.0:
        raise ValueError(f"perceived.pos: {pos.tolist()} is beyond the arm's reach (2 m)")
    quat = quat / np.linalg.norm(quat)
    surface = msg.get("surface")
    if surface is None:
        normal = normalized_quat_to_mat(quat)[:, 2]
        point = pos.copy()
    else:
        if not isinstance(surface, dict):
            raise ValueError("surface: expected {\"point\": [x, y, z], \"normal\": [x, y, z]}")
        point = _vec(surface.get("point"), 3, "surface.point")
        normal = _vec(surface.get("normal"), 3, "surface.normal")
        if np.linalg.norm(normal) < 1e-6:
            raise ValueError("surface.normal: must not be zero")
        normal = normal / np.linalg.norm(normal)
    out = {"pos": pos, "quat": quat, "rot": normalized_quat_to_mat(quat),
           "surface_point": point, "surface_normal": normal}
    spec = msg.get("spec")
    out["extent"] = _extent(spec)
    out["parts"] = _part_boxes(spec)
    out["mass"], out["com"] = _mass_com(spec)
    out["volume"] = _volume(spec)
    out["object"] = msg.get("object", "")
    return out


def _part_box(part: Any) -> tuple[np.ndarray, np.ndarray] | None:
    """(lo, hi) corners of one part's bounding box in the object frame, or None."""
    try:
        pos = _vec(part.get("pos", [0, 0, 0]), 3, "part.pos")
        size = [float(x) for x in part.get("size", [])]
        euler = _vec(part.get("euler_deg", [0, 0, 0]), 3, "part.euler_deg")
    except (ValueError, TypeError, AttributeError):
        return None
    t = part.get("type")
    if t == "box" and len(size) == 3:
        half = np.array(size)
    elif t in ("cylinder", "capsule") and len(size) >= 2:
        r, h = size[0], size[1] + (size[0] if t == "capsule" else 0.0)
        half = np.array([r, r, h])
    elif t == "sphere" and size:
        half = np.full(3, size[0])
    elif t == "ellipsoid" and len(size) == 3:
        half = np.array(size)
    else:
        return None
    if not np.all(np.isfinite(half)):
        return None
    ext = np.abs(_euler_xyz(np.radians(euler))) @ half
    return pos - ext, pos + ext


def _part_boxes(spec: Any) -> list[tuple[np.ndarray, np.ndarray]]:
    """Bounding boxes (lo, hi) of the spec's parts in the object frame (empty if unknown)."""
    if not isinstance(spec, dict) or not isinstance(spec.get("parts"), list):
        return []
    return [b for b in (_part_box(p) for p in spec["parts"]) if b is not None]


def cross_section(parts: list, x: float) -> tuple[float, float, float]:
    """(half-width across the long axis, lowest, highest point) of the parts that
    cover station `x` along the object's long axis (object frame); zeros if none."""
    cover = [(lo, hi) for lo, hi in parts if lo[0] <= x <= hi[0]]
    if not cover:
        return 0.0, 0.0, 0.0
    w = max(max(abs(lo[1]), abs(hi[1])) for lo, hi in cover)
    return w, min(lo[2] for lo, _ in cover), max(hi[2] for _, hi in cover)


def thick_station(per: dict, min_width: float, hold_margin: float = 0.02,
                  step: float = 0.0025) -> float | None:
    """The station nearest the centre of mass where the object is at least
    `min_width` [m, half-width] thick for `hold_margin` either side (so the
    perception error does not put the fingers on a thin part: a screwdriver's
    shaft beside its handle); None if the centre of mass is already there, the
    parts are unknown, or no part is that thick. Nothing per object."""
    parts = per.get("parts") or []
    if not parts or min_width <= 0:
        return None
    com_x = float(per["com"][0])
    x_lo = min(lo[0] for lo, _ in parts)
    x_hi = max(hi[0] for _, hi in parts)
    xs = np.arange(x_lo, x_hi + step / 2, step)
    prof = np.array([cross_section(parts, float(x))[0] for x in xs])

    def ok(x: float) -> bool:
        win = np.abs(xs - x) <= max(hold_margin, step / 2)
        return bool(np.min(prof[win]) >= min_width - 1e-9)

    if ok(com_x):
        return None
    good = [float(x) for x in xs if ok(float(x))]
    return min(good, key=lambda x: abs(x - com_x)) if good else None


def grasp_station(per: dict, finger_span: float = 0.045, margin: float = 0.01,
                  tol: float = 0.01, step: float = 0.0025, min_width: float = 0.0,
                  hold_margin: float = 0.0, near: float | None = None) -> tuple[float, float]:
    """Where along the long axis (object x) to centre the hand, and the widest
    cross-section the fingers may meet there.

    The fingertips reach `finger_span` [m] either side of the hand centre along
    the long axis; with `margin` for the perception error, every station in that
    window must be no wider (within `tol`) than the centre, so no finger lands
    on a protruding part (a hammer head); a narrower part (a screwdriver's shaft)
    is allowed, as the pivot torque of a grasp far from the centre of mass costs
    more. With `min_width` > 0, parts thinner than it are avoided when possible:
    the cross-section is at least `min_width` for `hold_margin` either side of
    the station (see also `thick_station`, which applies that rule alone).
    Of the stations that pass, the one
    nearest the centre of mass (or `near`); the margin is relaxed if none pass; the centre of
    mass when the parts are unknown. Works for any spec: nothing per object.
    """
    com_x = float(per["com"][0]) if near is None else float(near)
    parts = per.get("parts") or []
    if not parts:
        return com_x, float(per["extent"][1])
    x_lo = min(lo[0] for lo, _ in parts)
    x_hi = max(hi[0] for _, hi in parts)
    xs = np.arange(x_lo, x_hi + step / 2, step)
    prof = np.array([cross_section(parts, float(x)) for x in xs])
    # a thin part (a screwdriver's shaft) is a poor pinch: take a part at least
    # min_width thick (or the thickest there is) if it fits the fingers at all
    thick = min(min_width, float(prof[:, 0].max())) if min_width > 0 else 0.0
    for m, need in [(mm, thick) for mm in (margin, margin / 2, 0.0)] + [(mm, 0.0) for mm in (margin, margin / 2, 0.0)]:
        w = finger_span + m
        best = None
        for i, x in enumerate(xs):
            if x - w < x_lo - 1e-9 or x + w > x_hi + 1e-9:
                continue
            if need > 0 and np.min(prof[np.abs(xs - x) <= max(hold_margin, step / 2), 0]) < need - 1e-9:
                continue
            win = np.abs(xs - x) <= w
            sticks_out = (prof[win] - prof[i]) * np.array([1.0, -1.0, 1.0])  # wider, lower, higher
            if np.any(sticks_out > tol):  # a protruding part in the fingers' way
                continue
            if best is None or abs(x - com_x) < abs(best - com_x):
                best = float(x)
        if best is not None:
            if abs(best - com_x) < step:
                best = com_x
            win = np.abs(xs - best) <= w
            return best, float(prof[win, 0].max())
    return com_x, float(per["extent"][1])


def _extent(spec: Any) -> np.ndarray:
    """Half-extents of the object's bounding box in its own frame [m] (a default
    small object when no shape is known)."""
    boxes = _part_boxes(spec)
    if not boxes:
        return np.array([0.08, 0.02, 0.02])
    lo = np.min([b[0] for b in boxes], axis=0)
    hi = np.max([b[1] for b in boxes], axis=0)
    return (hi - lo) / 2


def _euler_xyz(e: np.ndarray) -> np.ndarray:
    def rx(a: float) -> np.ndarray:
        return np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])

    def ry(a: float) -> np.ndarray:
        return np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])

    def rz(a: float) -> np.ndarray:
        return np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])

    return rx(e[0]) @ ry(e[1]) @ rz(e[2])


def _part_volume(part: Any) -> float | None:
    """One part's volume [m^3] from its type and size (half-sizes, as MuJoCo's), or None."""
    try:
        t, s = part.get("type"), [float(x) for x in part.get("size", [])]
    except (TypeError, ValueError, AttributeError):
        return None
    if t == "box" and len(s) == 3:
        v = 8 * s[0] * s[1] * s[2]
    elif t == "cylinder" and len(s) >= 2:
        v = math.pi * s[0] ** 2 * 2 * s[1]
    elif t == "capsule" and len(s) >= 2:
        v = math.pi * s[0] ** 2 * 2 * s[1] + 4 / 3 * math.pi * s[0] ** 3
    elif t == "sphere" and s:
        v = 4 / 3 * math.pi * s[0] ** 3
    elif t == "ellipsoid" and len(s) == 3:
        v = 4 / 3 * math.pi * s[0] * s[1] * s[2]
    else:
        return None
    return v if math.isfinite(v) and v > 0 else None


def _volume(spec: Any) -> float | None:
    """The perceived object's volume [m^3] (the sum of its parts'), None if a part's is unknown."""
    if not isinstance(spec, dict) or not isinstance(spec.get("parts"), list) or not spec["parts"]:
        return None
    vols = [_part_volume(p) for p in spec["parts"]]
    return None if any(v is None for v in vols) else float(sum(vols))  # type: ignore[arg-type]


def _mass_com(spec: Any) -> tuple[float | None, np.ndarray]:
    """Total mass [kg] and centre of mass in the object frame, from an object spec. A
    spec without masses (a perception system sees shape, not mass): mass None and the
    centre of the parts' volume, the centre of mass of a uniformly dense object."""
    try:
        parts = spec["parts"]
        pos = np.array([[float(x) for x in p.get("pos", [0, 0, 0])] for p in parts])
        if not np.all(np.isfinite(pos)):
            return None, np.zeros(3)
        if all("mass" in p for p in parts):
            masses = np.array([float(p["mass"]) for p in parts])
            if np.all(np.isfinite(masses)) and masses.sum() > 0:
                return float(masses.sum()), (masses[:, None] * pos).sum(axis=0) / masses.sum()
        vols = [_part_volume(p) for p in parts]
        if vols and all(v is not None for v in vols):
            w = np.array(vols, float)
            return None, (w[:, None] * pos).sum(axis=0) / w.sum()
    except (TypeError, KeyError, ValueError, AttributeError):
        pass
    return None, np.zeros(3)
