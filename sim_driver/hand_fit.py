"""Which objects a BH8-280 can close around from above while they lie on a table.

The limits follow from the hand's geometry (``hal.hand.BH280_GEOMETRY``: knuckle 25 mm
from the palm centre, 50 mm to the inner joint, inner link 70 mm, distal link 57 mm
bent 42 deg, coupled at 1/3 of the inner angle) and from how the controller grasps
(``control.primitives.preshape``: a cup pre-shape across the long axis of an elongated
object, a tripod around a compact one, the cage opened 30 mm beyond the perceived
half-width for the perception error plus 12 mm of clearance).

An object *fits* when, in its rest pose (object frame z up):

- grasp width ``w`` <= :attr:`HandLimits.max_width`. ``w`` is the smaller horizontal
  extent for an elongated object (long > 1.8 x short, the controller's cup) and the
  larger one for a compact object (the tripod cages both). The widest cage whose distal
  links still point down at the object (distal link at or past vertical: inner angle
  >= 0.63 rad) has its fingertips 128 mm from the palm centre; less the 42 mm margin,
  that cages a half-width of 86 mm: ``w`` <= 172 mm.
- height ``h`` <= the fingertips' depth below the palm when they are at the object's
  sides (radius ``w / 2``): with the palm just above the object's top, the fingertips
  then reach the table beside it, so they close below its middle (the paper's landing:
  fingertips on the support surface). The deepest reach is 107 mm (inner 1.0 rad).
- height >= :attr:`HandLimits.min_height` (8 mm, the library's cellphone: the thinnest
  object the pick-and-place is known to lift; the fingertip's end face is 14 mm).
- length (larger horizontal extent) <= :attr:`HandLimits.max_length` (400 mm: the
  evaluation places objects in an 18 x 30 cm region and carries them 10 cm; the
  library's longest, the hammer, is 330 mm).
- mass <= :attr:`HandLimits.max_mass` (1.0 kg: the WAM's 3 kg payload less the 1.1 kg
  hand leaves 1.9 kg; three fingertips at about 15 N each (1.8 N m at the inner joint)
  hold 1 kg with friction 0.5 at a safety factor above 2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from grasp_hal.hal.hand import BH280_GEOMETRY, BH280_RANGES, HandGeometry
from grasp_hal.sim_driver.object_spec import ObjectSpec

#: The controller's cup/tripod rule (preshape.choose_preshape): elongated above this ratio.
ELONGATED_RATIO = 1.8
#: Cage margin beyond the perceived half-width [m]: 30 mm perception error + 12 mm clearance.
CAGE_MARGIN = 0.042


def fingertip(inner: float, geom: HandGeometry = BH280_GEOMETRY) -> tuple[float, float]:
    """(radius from the palm centre, depth below the palm) of a fingertip [m] at inner
    angle ``inner`` [rad], the distal link at 1/3 of it (as preshape.fingertip_offset)."""
    a2 = inner + geom.distal_offset + BH280_RANGES.coupling * inner  # the distal link's direction
    r = (geom.knuckle_radius + geom.knuckle_to_inner + geom.inner_length * math.cos(inner)
         + geom.distal_length * math.cos(a2) - geom.tip_offset * math.sin(a2))
    z = (geom.inner_length * math.sin(inner) + geom.distal_length * math.sin(a2)
         + geom.tip_offset * math.cos(a2))
    return r, z


def _inner_at_radius(radius: float) -> float:
    """Inner angle [rad] at which the fingertip is ``radius`` [m] from the palm centre
    (the radius falls monotonically from 185 mm at 0 to 2 mm at 1.8 rad)."""
    lo, hi = 0.0, 1.8
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if fingertip(mid)[0] > radius:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def depth_at_radius(radius: float) -> float:
    """How far below the palm [m] the fingertips are when ``radius`` [m] from its centre."""
    return fingertip(_inner_at_radius(radius))[1]


def _widest_downward_cage() -> float:
    """Fingertip radius [m] at the smallest inner angle whose distal link points straight
    down (inner + offset + coupling * inner = pi / 2): opened wider, the fingertips
    would push outward, not down and in."""
    g = BH280_GEOMETRY
    inner = (math.pi / 2 - g.distal_offset) / (1.0 + BH280_RANGES.coupling)
    return fingertip(inner)[0]


@dataclass(frozen=True)
class HandLimits:
    """What the BH8-280 grasps from above, lying on a table (module docstring) [m, kg]."""

    max_width: float = 2.0 * (_widest_downward_cage() - CAGE_MARGIN)
    min_height: float = 0.008
    max_length: float = 0.40
    max_mass: float = 1.0


BH280_LIMITS = HandLimits()


@dataclass(frozen=True)
class Footprint:
    """An object's rest-pose extents [m]: length >= width horizontally, height up."""

    length: float
    width: float
    height: float

    @property
    def elongated(self) -> bool:
        return self.length > ELONGATED_RATIO * self.width

    @property
    def grasp_width(self) -> float:
        """The width the fingers close across: the short side (cup) or the long (tripod)."""
        return self.width if self.elongated else self.length


def footprint(spec: ObjectSpec) -> Footprint:
    """The rest-pose extents of ``spec`` (object frame z up)."""
    lo, hi = spec.bounding_box()
    ex, ey, ez = (float(v) for v in hi - lo)
    return Footprint(length=max(ex, ey), width=min(ex, ey), height=ez)


def fit_problems(spec: ObjectSpec, limits: HandLimits = BH280_LIMITS) -> list[str]:
    """Why ``spec`` does not fit the hand, one sentence per limit broken; [] if it fits."""
    f = footprint(spec)
    out = []
    w = f.grasp_width
    kind = "the short side: elongated, cup" if f.elongated else "the long side: compact, tripod"
    if w > limits.max_width:
        out.append(f"grasp width {w * 1e3:.1f} mm ({kind}) > {limits.max_width * 1e3:.1f} mm")
    else:
        reach = depth_at_radius(w / 2)
        if f.height > reach:
            out.append(f"height {f.height * 1e3:.1f} mm > {reach * 1e3:.1f} mm, the fingertips' depth "
                       f"below the palm at its sides ({w / 2 * 1e3:.1f} mm from the palm centre)")
    if f.height < limits.min_height:
        out.append(f"height {f.height * 1e3:.1f} mm < {limits.min_height * 1e3:.1f} mm")
    if f.length > limits.max_length:
        out.append(f"length {f.length * 1e3:.1f} mm > {limits.max_length * 1e3:.1f} mm")
    if spec.total_mass > limits.max_mass:
        out.append(f"mass {spec.total_mass:.3f} kg > {limits.max_mass:.3f} kg")
    return out


__all__ = ["BH280_LIMITS", "Footprint", "HandLimits", "depth_at_radius", "fingertip",
           "fit_problems", "footprint"]
