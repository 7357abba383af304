"""The BH8-280's graspable envelope: its kinematics against the controller's, its
limits, and objects refused for each limit with the reason named."""

from __future__ import annotations

import numpy as np
import pytest

from grasp_hal.control.primitives.preshape import fingertip_offset
from grasp_hal.sim_driver.hand_fit import BH280_LIMITS, depth_at_radius, fingertip, fit_problems, footprint
from grasp_hal.sim_driver.object_spec import ObjectSpec, PartSpec
from grasp_hal.sim_driver.objects import library


def _box(hx: float, hy: float, hz: float, mass: float = 0.2) -> ObjectSpec:
    return ObjectSpec(name="b", parts=(PartSpec(type="box", size=(hx, hy, hz), mass=mass),))


def test_fingertip_matches_the_controllers_preshape_kinematics() -> None:
    for inner in np.linspace(0.0, 2.4, 25):
        assert fingertip(float(inner)) == pytest.approx(fingertip_offset(float(inner)), abs=1e-12)


def test_depth_at_radius_inverts_the_fingertip_radius() -> None:
    for inner in (0.3, 0.8, 1.2, 1.6):
        r, z = fingertip(inner)
        assert depth_at_radius(r) == pytest.approx(z, abs=1e-9)
    assert max(depth_at_radius(r) for r in np.linspace(0.01, 0.18, 200)) == pytest.approx(0.1073, abs=5e-4)


def test_limits_follow_from_the_geometry() -> None:
    # distal link vertical at inner (pi/2 - 42 deg) / (4/3) = 0.628 rad: fingertip 128 mm out
    assert BH280_LIMITS.max_width == pytest.approx(2 * (0.1279 - 0.042), abs=1e-3)
    assert BH280_LIMITS.max_mass == 1.0 and BH280_LIMITS.min_height == 0.008


@pytest.mark.parametrize("name", sorted(library()))
def test_every_library_object_fits(name: str) -> None:
    assert fit_problems(library()[name]) == []


def test_objects_outside_the_envelope_are_refused_naming_the_limit() -> None:
    assert fit_problems(_box(0.1, 0.05, 0.02)) == []
    wide = fit_problems(_box(0.1, 0.09, 0.02))  # compact: the tripod cages the 200 mm side
    assert wide == ["grasp width 200.0 mm (the long side: compact, tripod) > 171.8 mm"]
    tall = fit_problems(_box(0.15, 0.03, 0.05))  # 100 mm tall, 60 mm wide, elongated
    assert tall == ["height 100.0 mm > 91.6 mm, the fingertips' depth below the palm at its sides "
                    "(30.0 mm from the palm centre)"]
    assert fit_problems(_box(0.07, 0.03, 0.003)) == ["height 6.0 mm < 8.0 mm"]
    assert fit_problems(_box(0.21, 0.02, 0.02)) == ["length 420.0 mm > 400.0 mm"]
    assert fit_problems(_box(0.1, 0.03, 0.03, mass=1.2)) == ["mass 1.200 kg > 1.000 kg"]


def test_footprint_of_a_lying_cylinder() -> None:
    f = footprint(library()["pipe"])
    assert (f.length, f.width, f.height) == pytest.approx((0.25, 0.0334, 0.0334))
    assert f.elongated and f.grasp_width == pytest.approx(0.0334)
