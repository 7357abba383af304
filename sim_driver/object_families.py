"""Random graspable objects from documented families, for evaluations beyond the library.

:func:`generate` draws ``count`` objects for a ``seed`` (object ``i`` depends only on
``(seed, i)``, so a longer run extends a shorter one) and :func:`write_object_file`
writes them in the object-file format of :mod:`sim_driver.objects`, which
``grasp-hal eval --object-file`` takes like any other. Families take turns (object ``i``
is of family ``i mod n``). Every object is drawn again until it fits the BH8-280 lying on
the table (:func:`sim_driver.hand_fit.fit_problems`: grasp width <= 172 mm, height <= the
fingertips' reach at its sides, 8 mm <= height, length <= 400 mm, mass <= 1 kg), so the
ranges below are the draws' and a few corners of them (a heavy steel head on a long
handle, a tall box on a wide one) are redrawn.

Families (sizes in [mm]; long axis along x, z up in the rest pose):

============  =====================================================================  ==============================
family        shape and ranges                                                       materials
============  =====================================================================  ==============================
cylinder      lying cylinder, pen to soup can: diameter 8-70, length 1.3 x diameter   plastic, filled, tube, wood
              (and >= 60) to 250
box           phone to block: length 50-200, width 30-min(length, 120), height        foam, packaged, wood, plastic,
              8-min(width, 80)                                                       electronics (height <= 20 only)
capsule       rounded bar (marker, roll, cucumber): diameter 10-60, length 60-220     plastic, wood, produce
              and >= 1.5 x diameter
ellipsoid     fruit, soap, stone: semi-axes x 30-90, y 20-min(x, 70), z 12 to         produce, plastic, foam, wood
              min(0.85 y, 50) (the shortest axis up: the stable rest)
tool          head across a handle end (hammer, mallet): handle length 150-330,       handle wood, plastic; head steel
              round (dia 16-35) or square (16-35); head 50-110 across, 18-30 square
tapered       2-4 coaxial cylinders along x (bottle, screwdriver, flashlight):        plastic, filled; steel for a
              widest diameter 20-70, each next 0.3-0.85 of the last (>= 5),           segment under 10 mm across
              segment length 20-150, total 100-300, thin end at +x or -x
paddle        flat blade on a round handle (spatula, brush, paddle): handle dia        handle wood, plastic; blade
              16-32, length 100-220; blade 40-100 wide, 60-140 long, 2-8 thick        plastic, wood, steel (<= 3 thick)
============  =====================================================================  ==============================

Densities [kg/m^3] are effective: the mass over the part's whole volume, so a hollow or
filled thing is one solid part. Ranges (anchored on the library and YCB objects):
foam 30-150 (YCB foam brick 150), packaged food 200-900 (YCB cracker box 206, sugar box
868), wood 500-800, tube 300-700 (hollow tubes; the PVC pipe 548), filled cans and
bottles 800-1200 (YCB soup can 1009), produce 850-1050, plastic 900-1400 (PP to PVC),
electronics 1500-2500 (the cellphone 2083), steel 7750-8050.

Rest poses: the tool, tapered and paddle families put their parts' axes on one line, so
a wider part (a tall head, a wide cylinder, a handle under a thin blade) can lift the
rest off the table. Their rest is found from the side profile: the lower convex hull
of the parts' bottom edges, and the hull edge under the centre of mass; the object is
turned about y to stand on that edge (as the library's marker and Maglite are), up to
20 deg, with the centre of mass at least 3 mm inside the edge (else drawn again). The
object format has no rest-pose field: the object frame with z up is the rest pose.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from grasp_hal.sim_driver.hand_fit import fit_problems
from grasp_hal.sim_driver.object_spec import ObjectSpec, PartSpec

#: Effective densities [kg/m^3] (module docstring).
MATERIALS: dict[str, tuple[float, float]] = {
    "foam": (30.0, 150.0),
    "packaged": (200.0, 900.0),
    "wood": (500.0, 800.0),
    "tube": (300.0, 700.0),
    "filled": (800.0, 1200.0),
    "produce": (850.0, 1050.0),
    "plastic": (900.0, 1400.0),
    "electronics": (1500.0, 2500.0),
    "steel": (7750.0, 8050.0),
}
MAX_COUNT = 1000
MAX_SEED = 2**32 - 1
MAX_TILT_DEG = 20.0
COM_MARGIN = 0.003  # [m] the centre of mass inside the contact edge
ATTEMPTS = 200  # draws per object before giving up (a family that cannot fit is a bug)

_COLOURS = {"foam": (0.85, 0.20, 0.20), "packaged": (0.90, 0.75, 0.45), "wood": (0.75, 0.58, 0.35),
            "tube": (0.90, 0.90, 0.85), "filled": (0.70, 0.15, 0.10), "produce": (0.55, 0.75, 0.20),
            "plastic": (0.15, 0.35, 0.80), "electronics": (0.08, 0.08, 0.10), "steel": (0.60, 0.60, 0.64)}


class _Redraw(Exception):
    """The draw broke a constraint: draw the object again."""


@dataclass(frozen=True)
class Generated:
    """One drawn object: its spec, family, and each part's material and density [kg/m^3]."""

    spec: ObjectSpec
    family: str
    materials: tuple[tuple[str, float], ...]
    tilt_deg: float


def volume(part: PartSpec) -> float:
    """Volume of a primitive [m^3]."""
    s = part.size
    if part.type == "box":
        return 8.0 * s[0] * s[1] * s[2]
    if part.type == "cylinder":
        return math.pi * s[0] ** 2 * 2.0 * s[1]
    if part.type == "capsule":
        return math.pi * s[0] ** 2 * 2.0 * s[1] + 4.0 / 3.0 * math.pi * s[0] ** 3
    if part.type == "ellipsoid":
        return 4.0 / 3.0 * math.pi * s[0] * s[1] * s[2]
    return 4.0 / 3.0 * math.pi * s[0] ** 3


class _Draw:
    """Parts drawn for one object: sizes to 0.1 mm, a density per part."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.parts: list[dict[str, Any]] = []
        self.materials: list[tuple[str, float]] = []

    def mm(self, lo: float, hi: float) -> float:
        """A length drawn uniformly in [lo, hi] mm, in [m], to 0.1 mm."""
        if hi < lo:
            raise _Redraw
        return round(float(self.rng.uniform(lo, hi)), 1) / 1000.0

    def pick(self, options: Sequence[str]) -> str:
        return str(options[int(self.rng.integers(len(options)))])

    def part(self, type_: str, size: Sequence[float], material: str, pos: Sequence[float] = (0, 0, 0),
             along_x: bool = False) -> None:
        """Add a part; ``along_x`` turns a cylinder's or capsule's axis onto x."""
        density = float(self.rng.uniform(*MATERIALS[material]))
        p = PartSpec(type=type_, size=tuple(size), mass=1.0)
        self.parts.append({"type": type_, "size": list(size), "pos": [float(v) for v in pos],
                           "euler_deg": [0.0, 90.0 if along_x else 0.0, 0.0],
                           "mass": density * volume(p), "rgba": [*_COLOURS[material], 1.0]})
        self.materials.append((material, density))


# ------------------------------------------------------------------------ families


def _cylinder(d: _Draw) -> None:
    dia = d.mm(8, 70)
    length = d.mm(max(60.0, 1.3 * dia * 1e3), 250)
    d.part("cylinder", (dia / 2, length / 2), d.pick(("plastic", "filled", "tube", "wood")), along_x=True)


def _box(d: _Draw) -> None:
    x = d.mm(50, 200)
    y = d.mm(30, min(x * 1e3, 120))
    z = d.mm(8, min(y * 1e3, 80))
    mats = ("foam", "packaged", "wood", "plastic") + (("electronics",) if z <= 0.020 else ())
    d.part("box", (x / 2, y / 2, z / 2), d.pick(mats))


def _capsule(d: _Draw) -> None:
    dia = d.mm(10, 60)
    length = d.mm(max(60.0, 1.5 * dia * 1e3), 220)
    d.part("capsule", (dia / 2, (length - dia) / 2), d.pick(("plastic", "wood", "produce")), along_x=True)


def _ellipsoid(d: _Draw) -> None:
    a = d.mm(30, 90)
    b = d.mm(20, min(a * 1e3, 70))
    c = d.mm(12, min(0.85 * b * 1e3, 50))
    d.part("ellipsoid", (a, b, c), d.pick(("produce", "plastic", "foam", "wood")))


def _tool(d: _Draw) -> None:
    length = d.mm(150, 330)
    handle_mat = d.pick(("wood", "plastic"))
    head_across, head_side = d.mm(50, 110), d.mm(18, 30)
    x_head = length / 2 - head_side / 2  # the head across the handle's +x end
    if d.rng.random() < 0.5:
        d.part("cylinder", (d.mm(8, 17.5), length / 2), handle_mat, along_x=True)
    else:
        side = d.mm(16, 35)
        d.part("box", (length / 2, side / 2, side / 2), handle_mat)
    d.part("box", (head_side / 2, head_across / 2, head_side / 2), "steel", pos=(x_head, 0, 0))


def _tapered(d: _Draw) -> None:
    n = int(d.rng.integers(2, 5))
    radii = [d.mm(20, 70) / 2]
    for _ in range(n - 1):
        radii.append(max(0.0025, round(radii[-1] * float(d.rng.uniform(0.3, 0.85)) * 1e4) / 1e4))
    lengths = [d.mm(20, 150) for _ in range(n)]
    total = sum(lengths)
    if not 0.100 <= total <= 0.300:
        raise _Redraw
    sign = 1.0 if d.rng.random() < 0.5 else -1.0  # the thin end at +x or at -x
    x = -sign * total / 2
    for r, seg in zip(radii, lengths, strict=True):
        mat = "steel" if r < 0.005 else d.pick(("plastic", "filled"))
        d.part("cylinder", (r, seg / 2), mat, pos=(x + sign * seg / 2, 0, 0), along_x=True)
        x += sign * seg


def _paddle(d: _Draw) -> None:
    h_len, h_r = d.mm(100, 220), d.mm(8, 16)
    b_len, b_wid, b_thk = d.mm(60, 140), d.mm(40, 100), d.mm(2, 8)
    d.part("cylinder", (h_r, h_len / 2), d.pick(("wood", "plastic")), pos=(-b_len / 2, 0, 0), along_x=True)
    blade = d.pick(("plastic", "wood") + (("steel",) if b_thk <= 0.003 else ()))
    d.part("box", (b_len / 2, b_wid / 2, b_thk / 2), blade, pos=(h_len / 2, 0, 0))


FAMILIES: dict[str, Callable[[_Draw], None]] = {
    "cylinder": _cylinder, "box": _box, "capsule": _capsule, "ellipsoid": _ellipsoid,
    "tool": _tool, "tapered": _tapered, "paddle": _paddle,
}
#: Families whose rest is found from the side profile (parts on one axis, may tilt).
TILTING = ("tool", "tapered", "paddle")


# ------------------------------------------------------------------------- rest pose


def _lower_hull(points: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """Lower convex hull of (x, z) points, left to right (Andrew's monotone chain)."""
    hull: list[tuple[float, float]] = []
    for p in sorted(set(points)):
        while len(hull) >= 2:
            (ax, az), (bx, bz) = hull[-2], hull[-1]
            if (bx - ax) * (p[1] - az) - (bz - az) * (p[0] - ax) <= 0:  # not a left turn
                hull.pop()
            else:
                break
        hull.append(p)
    return hull


def rest_tilt(parts: Sequence[dict[str, Any]]) -> float:
    """The turn about y [rad] that sets parts on one x axis on their resting hull edge.

    Each part (a box, or a cylinder along x) touches the table along its bottom edge
    from its x_min to its x_max at z = its centre - its half-height.
    """
    pts, mass, mx, mz = [], 0.0, 0.0, 0.0
    for p in parts:
        half_x = p["size"][1] if p["type"] == "cylinder" else p["size"][0]
        half_z = p["size"][0] if p["type"] == "cylinder" else p["size"][2]
        x, z = p["pos"][0], p["pos"][2]
        pts += [(x - half_x, z - half_z), (x + half_x, z - half_z)]
        mass += p["mass"]
        mx += p["mass"] * x
        mz += p["mass"] * z
    cx, cz = mx / mass, mz / mass
    hull = _lower_hull(pts)
    for (ax, az), (bx, bz) in zip(hull, hull[1:], strict=False):
        th = math.atan2(bz - az, bx - ax)
        c, s = math.cos(th), math.sin(th)
        if ax * c + az * s + COM_MARGIN <= cx * c + cz * s <= bx * c + bz * s - COM_MARGIN:
            if abs(math.degrees(th)) > MAX_TILT_DEG:
                raise _Redraw
            return th
    raise _Redraw  # the centre of mass over a hull corner: tips either way


def _tilted(parts: list[dict[str, Any]], th: float) -> list[dict[str, Any]]:
    """The parts turned by ``th`` [rad] about y (x' = x cos + z sin, z' = z cos - x sin)."""
    c, s = math.cos(th), math.sin(th)
    out = []
    for p in parts:
        x, y, z = p["pos"]
        q = dict(p, pos=[x * c + z * s, y, z * c - x * s])
        q["euler_deg"] = [0.0, p["euler_deg"][1] + math.degrees(th), 0.0]
        out.append(q)
    return out


# ------------------------------------------------------------------------ generator


def _check_range(name: str, value: object, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise ValueError(f"{name} must be an integer in {lo}..{hi}, got {value!r}")
    return value


def check_families(families: Sequence[str] | None) -> tuple[str, ...]:
    """The families to draw from (all when None), refusing unknown names."""
    if families is None:
        return tuple(FAMILIES)
    fams = tuple(families)
    bad = [f for f in fams if f not in FAMILIES]
    if bad or not fams:
        raise ValueError(f"families must be a non-empty list of {', '.join(FAMILIES)}; got {list(fams)!r}")
    return fams


def generate_one(seed: int, index: int, family: str) -> Generated:
    """Object ``index`` of ``seed``, of ``family``, redrawn until it fits the hand."""
    rng = np.random.default_rng([seed, index])
    name = f"{family}-{seed}-{index}"
    for _ in range(ATTEMPTS):
        d = _Draw(rng)
        try:
            FAMILIES[family](d)
            th = rest_tilt(d.parts) if family in TILTING else 0.0
        except _Redraw:
            continue
        parts = _tilted(d.parts, th) if th else d.parts
        mats = "; ".join(f"{m} {rho:.0f} kg/m^3" for m, rho in d.materials)
        desc = (f"generated by sim_driver.object_families: family {family}, seed {seed}, object {index}; "
                f"{mats}; rest tilted {math.degrees(th):.2f} deg about y")
        spec = ObjectSpec.from_dict({"name": name, "description": desc, "parts": parts})
        if not fit_problems(spec):
            return Generated(spec=spec, family=family, materials=tuple(d.materials), tilt_deg=math.degrees(th))
    raise RuntimeError(f"family {family}: no object fitting the hand in {ATTEMPTS} draws (seed {seed}, {index})")


def generate(count: int, seed: int, families: Sequence[str] | None = None) -> list[Generated]:
    """``count`` objects for ``seed``, the families taking turns.

    Raises:
        ValueError: naming ``count`` (1..1000), ``seed`` (0..2**32-1) or ``families``.
    """
    _check_range("count", count, 1, MAX_COUNT)
    _check_range("seed", seed, 0, MAX_SEED)
    fams = check_families(families)
    return [generate_one(seed, i, fams[i % len(fams)]) for i in range(count)]


def write_object_file(objects: Sequence[Generated], path: str | Path) -> Path:
    """Write ``objects`` as a JSON object file (``{"objects": [...]}``)."""
    path = Path(path)
    if path.suffix.lower() != ".json":
        raise ValueError(f"out must be a .json file, got {str(path)!r}")
    data = {"objects": [g.spec.to_dict() for g in objects]}
    path.write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")
    return path


__all__ = ["FAMILIES", "MATERIALS", "MAX_COUNT", "MAX_SEED", "Generated", "check_families",
           "generate", "generate_one", "rest_tilt", "volume", "write_object_file"]
