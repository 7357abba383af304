"""Pre-shapes and the launch pose (paper section 5).

The pre-shape depends weakly on the object: from the perceived bounding shape,
elongated objects (pen, screwdriver, hammer, pipe, Maglite) get the cup-like
pre-shape, with F1/F2 on one side of the long axis and F3 on the other; compact
ones a tripod. The opening is chosen wide enough to cage the object despite
the perception error. Works for any object spec: nothing is per object.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from grasp_hal.control import _fast
from grasp_hal.hal.hand import BH280_GEOMETRY, BH280_RANGES, HandGeometry


def fingertip_offset(inner: float, geom: HandGeometry = BH280_GEOMETRY) -> tuple[float, float]:
    """(radial distance from the palm centre, depth below the palm) of a fingertip
    [m] at inner angle `inner` with the distal at inner/3 (F3's geometry)."""
    a2 = inner + geom.distal_offset + inner / 3  # the distal link's direction
    # the fingertip: distal_length along the link, tip_offset across it toward the pad
    r = (geom.knuckle_radius + geom.knuckle_to_inner + geom.inner_length * math.cos(inner)
         + geom.distal_length * math.cos(a2) - geom.tip_offset * math.sin(a2))
    z = (geom.inner_length * math.sin(inner) + geom.distal_length * math.sin(a2)
         + geom.tip_offset * math.cos(a2))
    return r, z


@dataclass(frozen=True)
class Preshape:
    inner: float  # inner-link angle of all fingers [rad]
    spread: float  # [rad]
    kind: str  # "cup" or "tripod"
    tip_depth: float  # fingertips below the palm [m]
    cage_radius: float  # fingertips' distance from the palm centre [m]


def choose_preshape(extent: np.ndarray, position_margin: float = 0.03, cup_spread: float = 0.25) -> Preshape:
    """Pick the pre-shape from the perceived object's half-extents (object frame,
    x = long axis in the rest pose)."""
    hx, hy = float(extent[0]), float(extent[1])
    elongated = hx > 1.8 * hy
    if elongated:
        kind, spread = "cup", cup_spread
        need = hy + position_margin + 0.012
    else:
        kind, spread = "tripod", math.radians(60)
        need = max(hx, hy) + position_margin + 0.012
    # close from wide open until the cage is just wide enough (narrower = tips nearer the object)
    inner = 0.2
    for cand in np.arange(1.2, 0.15, -0.02):
        r, _ = fingertip_offset(float(cand))
        if r >= need:
            inner = float(cand)
            break
    r, z = fingertip_offset(inner)
    return Preshape(inner=inner, spread=spread, kind=kind, tip_depth=z, cage_radius=r)


def launch_pose(obj_pos: np.ndarray, obj_rot: np.ndarray, surface_point: np.ndarray,
                normal: np.ndarray, pre: Preshape, hover: float,
                current_x: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Palm pose centred above the object, fingertip plane parallel to the surface,
    fingertips `hover` [m] above it; the fingers close across the object's long axis."""
    n = normal / _fast.norm(normal)
    axis = obj_rot[:, 0] - np.dot(obj_rot[:, 0], n) * n
    if _fast.norm(axis) < 1e-6:
        axis = np.cross(n, [0.0, 1.0, 0.0])
    axis /= _fast.norm(axis)
    z = -n
    x = np.cross(n, axis)  # across the long axis
    x /= _fast.norm(x)
    if current_x is not None and np.dot(x, current_x) < 0:
        x = -x
    y = np.cross(z, x)
    rot = np.column_stack([x, y, z])
    # centre over the object, on the surface
    foot = obj_pos - np.dot(obj_pos - surface_point, n) * n
    pos = foot + n * (pre.tip_depth + hover)
    return pos, rot


FLAT_RATIO = 0.7


def auto_grasp_mode(perception: dict | None, flat_ratio: float = FLAT_RATIO) -> str:
    """Pinch or envelop, from the perceived object's bounding shape (no per-object code).

    A round cross-section (a pen, a Maglite, a pipe: height about its width)
    is held well by the fingertips: pinch. A flat one (a cellphone, a hammer
    with its head across the handle: height under `flat_ratio` of the width)
    rolls or slips out of three fingertips and is wrapped: envelop. Measured
    in simulation over 4 trials per object and mode (tools/batch_trials.py):
    cellphone 0/4 pinch, 3/4 envelop; hammer 0/4 pinch (the head rolls it out),
    4/4 envelop; Maglite 4/4 pinch, 3/4 envelop."""
    if perception is None:
        return "pinch"
    ext = np.asarray(perception["extent"], float)
    return "envelop" if ext[2] < flat_ratio * ext[1] else "pinch"


THIN_HEIGHT = 0.016  # m: about the fingertip's end face (14 mm across, GraspIt's mesh)


#: F_t of a thin object's grasp [N] (GraspParams.f_attract is 2): pressed onto
#: the table harder, the flat end faces do not ride up over a low edge (a
#: cellphone's) as the fingers curl
THIN_ATTRACT = 6.0
#: the hold's squeeze_advance for a thin or a light object [rad] (LiftParams' is
#: 0.25): a pen pinched between flat end faces is squeezed out when the fingers
#: are driven on past the pinch (the end face tilts up); a light object
#: (pick_place._object_choice) is held by the pinch alone and pushed about by a squeeze
THIN_SQUEEZE = 0.03


def flat_distal_inner(geom: HandGeometry = BH280_GEOMETRY, coupling: float = BH280_RANGES.coupling) -> float:
    """The inner angle at which the distal link (at `coupling` of it, before a
    breakaway) lies parallel to the palm [rad]: inner + offset + coupling * inner = pi."""
    return (math.pi - geom.distal_offset) / (1.0 + coupling)


def thin_object(perception: dict | None, height: float = THIN_HEIGHT) -> bool:
    """An object lower than the fingertip's end face (a cellphone, a pen): the
    fingertips meet it with their end faces, low on the table, and ride up over
    it unless pressed down. Its grasp (pick_place._object_choice) closes only until
    the distal links lie flat (flat_distal_inner), keeps each finger pushing
    after contact and presses the fingertips onto the surface harder
    (THIN_ATTRACT); the lift and the transport hold it where it was pinched
    (THIN_SQUEEZE)."""
    if perception is None:
        return False
    return bool(2 * float(np.asarray(perception["extent"], float)[2]) < height)
