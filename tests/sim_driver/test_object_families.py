"""Generated objects: deterministic, inside the documented ranges, masses from the
documented densities, fitting the hand, and each resting on the table in MuJoCo."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from _sim_helpers import make_driver, quat_angle_deg

from grasp_hal.sim_driver.hand_fit import fit_problems
from grasp_hal.sim_driver.object_families import FAMILIES, MATERIALS, Generated, generate, volume
from grasp_hal.sim_driver.object_mjcf import mjcf_body
from grasp_hal.sim_driver.object_spec import ObjectSpec, PartSpec
from grasp_hal.sim_driver.scene import ROBOT_BASE, scene_mjcf

N = 8 * len(FAMILIES)  # 56: eight of each family
OBJECTS = generate(N, 11)
MM = 1e-3
EPS = 1e-9

# family: the materials each part may be made of, in part order (module docstring)
ALLOWED = {
    "cylinder": [{"plastic", "filled", "tube", "wood"}],
    "box": [{"foam", "packaged", "wood", "plastic", "electronics"}],
    "capsule": [{"plastic", "wood", "produce"}],
    "ellipsoid": [{"produce", "plastic", "foam", "wood"}],
    "tool": [{"wood", "plastic"}, {"steel"}],
    "paddle": [{"wood", "plastic"}, {"plastic", "wood", "steel"}],
}


def _within(v: float, lo: float, hi: float) -> bool:
    return lo - EPS <= v <= hi + EPS


def _axis_length(p: PartSpec) -> float:
    """Length along the part's own axis (x for a box, z for a cylinder or capsule) [m]."""
    if p.type == "box":
        return 2 * p.size[0]
    return 2 * p.size[1] + (2 * p.size[0] if p.type == "capsule" else 0.0)


def _check_shape(g: Generated) -> None:
    parts = g.spec.parts
    if g.family == "cylinder":
        (p,) = parts
        dia, length = 2 * p.size[0], 2 * p.size[1]
        assert p.type == "cylinder" and _within(dia, 8 * MM, 70 * MM)
        assert _within(length, max(60 * MM, 1.3 * dia), 250 * MM)
    elif g.family == "box":
        (p,) = parts
        x, y, z = (2 * s for s in p.size)
        assert _within(x, 50 * MM, 200 * MM) and _within(y, 30 * MM, min(x, 120 * MM))
        assert _within(z, 8 * MM, min(y, 80 * MM))
        assert g.materials[0][0] != "electronics" or z <= 20 * MM + EPS
    elif g.family == "capsule":
        (p,) = parts
        dia, length = 2 * p.size[0], _axis_length(p)
        assert p.type == "capsule" and _within(dia, 10 * MM, 60 * MM)
        assert _within(length, max(60 * MM, 1.5 * dia), 220 * MM)
    elif g.family == "ellipsoid":
        (p,) = parts
        a, b, c = p.size
        assert _within(a, 30 * MM, 90 * MM) and _within(b, 20 * MM, min(a, 70 * MM))
        assert _within(c, 12 * MM, min(0.85 * b, 50 * MM))
    elif g.family == "tool":
        handle, head = parts
        assert _within(_axis_length(handle), 150 * MM, 330 * MM)
        section = 2 * handle.size[0] if handle.type == "cylinder" else 2 * handle.size[1]
        assert _within(section, 16 * MM, 35 * MM)
        assert head.type == "box" and _within(2 * head.size[1], 50 * MM, 110 * MM)
        assert _within(2 * head.size[0], 18 * MM, 30 * MM) and head.size[0] == head.size[2]
    elif g.family == "tapered":
        assert 2 <= len(parts) <= 4 and all(p.type == "cylinder" for p in parts)
        radii = [p.size[0] for p in parts]
        assert _within(2 * radii[0], 20 * MM, 70 * MM)
        for r0, r1 in zip(radii, radii[1:], strict=False):
            assert r1 < r0 and (r1 >= 0.3 * r0 - 1e-4 or r1 == 0.0025)
        lengths = [2 * p.size[1] for p in parts]
        assert all(_within(s, 20 * MM, 150 * MM) for s in lengths)
        assert _within(sum(lengths), 100 * MM, 300 * MM)
        for p, (mat, _) in zip(parts, g.materials, strict=True):
            assert (mat == "steel") == (p.size[0] < 0.005)
    elif g.family == "paddle":
        handle, blade = parts
        assert handle.type == "cylinder" and _within(2 * handle.size[0], 16 * MM, 32 * MM)
        assert _within(_axis_length(handle), 100 * MM, 220 * MM)
        assert _within(2 * blade.size[0], 60 * MM, 140 * MM) and _within(2 * blade.size[1], 40 * MM, 100 * MM)
        assert _within(2 * blade.size[2], 2 * MM, 8 * MM)
        assert g.materials[1][0] != "steel" or 2 * blade.size[2] <= 3 * MM + EPS
    else:  # pragma: no cover
        raise AssertionError(g.family)


def test_same_count_and_seed_give_the_same_objects() -> None:
    again = generate(N, 11)
    assert [g.spec for g in again] == [g.spec for g in OBJECTS]
    assert [g.spec for g in generate(10, 11)] == [g.spec for g in OBJECTS[:10]]  # object i: (seed, i)
    other = generate(N, 12)
    assert all(a.spec.parts != b.spec.parts for a, b in zip(other, OBJECTS, strict=True))
    assert [g.family for g in OBJECTS[:7]] == list(FAMILIES)
    assert len({g.spec.name for g in OBJECTS}) == N


@pytest.mark.parametrize("g", OBJECTS, ids=[g.spec.name for g in OBJECTS])
def test_generated_object_is_in_its_documented_ranges_and_fits_the_hand(g: Generated) -> None:
    _check_shape(g)
    assert fit_problems(g.spec) == []
    assert abs(g.tilt_deg) <= 20.0
    for i, (part, (mat, rho)) in enumerate(zip(g.spec.parts, g.materials, strict=True)):
        lo, hi = MATERIALS[mat]
        assert lo <= rho <= hi
        assert part.mass == pytest.approx(rho * volume(part), rel=1e-12)
        if g.family in ALLOWED:
            assert mat in ALLOWED[g.family][i]
        else:
            assert mat in {"plastic", "filled", "steel"}
        for s in part.size:  # lengths drawn to 0.1 mm: half-sizes in steps of 0.05 mm
            assert abs(s * 2e4 - round(s * 2e4)) < 1e-6
    assert f"family {g.family}" in g.spec.description


def test_tilting_families_have_tilted_rests() -> None:
    tilted = [g for g in generate(3 * N, 5) if abs(g.tilt_deg) > 0.1]
    assert {g.family for g in tilted} >= {"tool", "tapered"}


def test_bad_arguments_name_the_field_and_the_range() -> None:
    with pytest.raises(ValueError, match=r"^count must be an integer in 1\.\.1000, got 0$"):
        generate(0, 1)
    with pytest.raises(ValueError, match=r"^count must be an integer in 1\.\.1000, got 1001$"):
        generate(1001, 1)
    with pytest.raises(ValueError, match=r"^seed must be an integer in 0\.\.4294967295, got -1$"):
        generate(1, -1)
    with pytest.raises(ValueError, match=r"^count must be an integer .* got 2\.5$"):
        generate(2.5, 1)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"^families must be a non-empty list of cylinder, box, .*'cone'"):
        generate(1, 1, ["box", "cone"])


def _settle(spec: ObjectSpec, seconds: float = 1.0) -> tuple[float, float, float]:
    """(shift [m], turn [deg], speed) of ``spec`` set on a plane at its lowest point."""
    body = mjcf_body(spec, "o", (0, 0, -spec.lowest_point_z()), (1, 0, 0, 0))
    xml = ('<mujoco><option timestep="0.001" integrator="implicitfast" cone="elliptic" impratio="10"/>'
           '<worldbody><geom name="floor" type="plane" size="1 1 0.1" condim="6" friction="1 0.02 0.0005"/>'
           f"{body}</worldbody></mujoco>")
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    start = data.qpos.copy()
    for _ in range(int(seconds / model.opt.timestep)):
        mujoco.mj_step(model, data)
    turn = np.zeros(3)
    mujoco.mju_subQuat(turn, data.qpos[3:7], start[3:7])
    return (float(np.linalg.norm(data.qpos[:3] - start[:3])), float(np.degrees(np.linalg.norm(turn))),
            float(np.linalg.norm(data.qvel)))


@pytest.mark.parametrize("g", OBJECTS, ids=[g.spec.name for g in OBJECTS])
def test_generated_object_builds_the_scene_and_rests_where_placed(g: Generated) -> None:
    model = mujoco.MjModel.from_xml_string(scene_mjcf(g.spec))  # the driver's whole scene
    assert model.body("object").mass[0] == pytest.approx(g.spec.total_mass, rel=1e-9)
    shift, turn, speed = _settle(g.spec)
    assert shift < 1e-3 and turn < 0.5 and speed < 1e-3, (shift, turn, speed)


@pytest.mark.parametrize("family", list(FAMILIES))
def test_generated_object_settles_on_the_drivers_table(family: str) -> None:
    g = next(o for o in OBJECTS if o.family == family)
    d = make_driver(active=False, object=g.spec.to_dict())
    d.reset_trial(seed=3)
    p0, q0 = d.object_pose()
    for _ in range(int(round(1.0 / d.control_period))):
        d.cycle()
    p, q = d.object_pose()
    assert np.linalg.norm(p - p0) < 1e-3 and quat_angle_deg(q, q0) < 0.5
    z_bottom = p[2] + ROBOT_BASE[2] + g.spec.lowest_point_z(q)
    xy = p[:2] + np.array(ROBOT_BASE[:2])
    assert abs(z_bottom - d.table.height_at(*xy)) < 2e-3
    assert math.isfinite(float(np.sum(d.data.qpos)))
