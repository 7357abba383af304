"""Numbers of the real robot (``shared/reference/robot-facts.md``), as data.

Angles [rad], lengths [m], masses [kg], inertias [kg m^2].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from grasp_hal.hal.arm import WAM7_LIMITS, JointLimits
from grasp_hal.hal.hand import BH280_GEOMETRY, BH280_RANGES, HandGeometry, HandRanges


@dataclass(frozen=True)
class DHRow:
    """One row of a standard DH table: T = Rz(q) Tz(d) Tx(a) Rx(alpha)."""

    alpha: float
    a: float
    d: float


#: libbarrett ``wam7w.conf``. Frame 0 is the arm base (at the J1/J2 axes).
WAM7_DH: tuple[DHRow, ...] = (
    DHRow(-math.pi / 2, 0.0, 0.0),
    DHRow(+math.pi / 2, 0.0, 0.0),
    DHRow(-math.pi / 2, 0.045, 0.55),
    DHRow(+math.pi / 2, -0.045, 0.0),
    DHRow(-math.pi / 2, 0.0, 0.30),
    DHRow(+math.pi / 2, 0.0, 0.0),
    DHRow(0.0, 0.0, 0.0609),
)

#: Height of frame 0 (the J1/J2 intersection) above the bottom of the base.
BASE_HEIGHT = 0.346

#: Link masses, Barrett inertial specification (2008) as in libbarrett.
WAM7_MASSES = (10.7677, 3.8749, 1.8023, 2.17266, 0.35656, 0.40916, 0.07548)

#: Centres of mass in the DH link frames.
WAM7_COMS = (
    (-0.00443, 0.12189, -0.00066),
    (-0.00237, 0.03106, 0.01542),
    (-0.03826, 0.20751, 0.00003),
    (0.00553, 0.00007, 0.11928),
    (0.00005, 0.02886, 0.00148),
    (-0.00006, -0.01686, 0.02419),
    (0.00015, 0.00007, -0.00335),
)

#: Diagonal of each link's inertia about its COM, in the link frame (Barrett's
#: spec; the small products of inertia are neglected).
WAM7_INERTIAS = (
    (0.13488, 0.11350, 0.09034),
    (0.02140, 0.01377, 0.01960),
    (0.05917, 0.00324, 0.05948),
    (0.01491, 0.01482, 0.00294),
    (0.00005, 0.00007, 0.00006),
    (0.00055, 0.00045, 0.00030),
    (0.00004, 0.00004, 0.00007),
)

#: Reflected rotor inertia [kg m^2] and viscous friction [N m s/rad] per joint:
#: the WAM's cable drives are backdrivable but not weightless.
WAM7_ARMATURE = (0.10, 0.10, 0.05, 0.05, 0.01, 0.01, 0.002)
WAM7_DAMPING = (0.5, 0.5, 0.3, 0.3, 0.05, 0.05, 0.01)


@dataclass(frozen=True)
class HandMasses:
    """jhu-lcsr ``barrett_model`` URDF: about 1.1 kg in all."""

    palm: float = 0.506
    knuckle: float = 0.141  # x2 (F1, F2)
    inner: float = 0.062  # x3
    distal: float = 0.041  # x3

    @property
    def total(self) -> float:
        return self.palm + 2 * self.knuckle + 3 * self.inner + 3 * self.distal


BH280_MASSES = HandMasses()


@dataclass(frozen=True)
class RobotDescription:
    dh: tuple[DHRow, ...] = WAM7_DH
    masses: tuple[float, ...] = WAM7_MASSES
    coms: tuple[tuple[float, float, float], ...] = WAM7_COMS
    inertias: tuple[tuple[float, float, float], ...] = WAM7_INERTIAS
    armature: tuple[float, ...] = WAM7_ARMATURE
    damping: tuple[float, ...] = WAM7_DAMPING
    limits: JointLimits = WAM7_LIMITS
    hand_geometry: HandGeometry = BH280_GEOMETRY
    hand_ranges: HandRanges = BH280_RANGES
    hand_masses: HandMasses = BH280_MASSES


WAM7_BH280 = RobotDescription()


def dh_transform(row: DHRow, q: float) -> np.ndarray:
    """4x4 homogeneous transform of one standard DH row at joint angle `q`."""
    cq, sq = math.cos(q), math.sin(q)
    ca, sa = math.cos(row.alpha), math.sin(row.alpha)
    return np.array(
        [
            [cq, -sq * ca, sq * sa, row.a * cq],
            [sq, cq * ca, -cq * sa, row.a * sq],
            [0.0, sa, ca, row.d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def dh_forward(q: np.ndarray, dh: tuple[DHRow, ...] = WAM7_DH) -> list[np.ndarray]:
    """Transforms of DH frames 1..7 in frame 0, the textbook way."""
    out = []
    t = np.eye(4)
    for row, qi in zip(dh, q, strict=True):
        t = t @ dh_transform(row, float(qi))
        out.append(t)
    return out
