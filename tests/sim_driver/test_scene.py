"""The simulated world: objects rest on the table, runs are reproducible,
trials hand out poses with the real perception error, and bad object specs
are refused before anything starts."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from _sim_helpers import ArmHold, hand_cmd, make_driver, quat_angle_deg

import grasp_hal.sim_driver.driver as driver_module
from grasp_hal.hal.driver import RobotState
from grasp_hal.hal.errors import ConfigurationError
from grasp_hal.hal.messages import Mode, StateMsg, encode_state
from grasp_hal.sim_driver.driver import READY_HAND, SimDriver
from grasp_hal.sim_driver.objects import library
from grasp_hal.sim_driver.scene import ROBOT_BASE

# ------------------------------------------------------------ resting objects


@pytest.mark.parametrize("name", sorted(library()))
def test_object_rests_on_the_table_without_drifting(name: str) -> None:
    d = make_driver(active=False, object=name)
    trial = d.reset_trial(name, seed=11)
    p0, q0 = d.object_pose()
    np.testing.assert_allclose(p0, trial["true"]["pos"])
    worst, worst_rot = 0.0, 0.0
    for _ in range(int(round(10.0 / d.control_period))):
        d.cycle()
        p, q = d.object_pose()
        worst = max(worst, float(np.linalg.norm(p - p0)))
        worst_rot = max(worst_rot, quat_angle_deg(q, q0))
    print(f"{name}: drift over 10 s {worst * 1e3:.2e} mm, {worst_rot:.2e} deg")
    assert d.time() == pytest.approx(10.0)
    assert worst < 1e-3, f"{name} drifted {worst * 1e3:.3f} mm"
    assert worst_rot < 1.0
    # and it is on the table, not sunk into it or floating
    spec = library()[name]
    z_bottom = p[2] + ROBOT_BASE[2] + spec.lowest_point_z(q)
    xy_world = p[:2] + np.array(ROBOT_BASE[:2])
    assert abs(z_bottom - d.table.height_at(*xy_world)) < 2e-3


# -------------------------------------------------------------- determinism


def _snapshot(s: RobotState) -> bytes:
    return encode_state(StateMsg(seq=0, mode=Mode.ACTIVE, robot=s))


def _run(d: SimDriver, seconds: float) -> list[RobotState]:
    """The same open-loop commands for any driver: close the fingers, and hold the
    arm on the posture it starts from (a PD on the physics state, not the sensors)."""
    hold = ArmHold(d)
    d.hand.command(hand_cmd((1.2, 1.0, 1.4), math.radians(90)))
    states = []
    for _ in range(int(round(seconds / d.control_period))):
        hold.cycle()
        states.append(d.read())
    return states


def test_same_seed_gives_identical_runs_bit_for_bit() -> None:
    runs = []
    for _ in range(2):
        d = make_driver(active=False, object="hammer", seed=7)
        d.reset_trial("hammer", seed=21)
        d.activate()
        states = _run(d, 1.0)
        runs.append(([_snapshot(s) for s in states], d.object_pose(), d.data.qpos.copy()))
    (a, pose_a, qpos_a), (b, pose_b, qpos_b) = runs
    assert len(a) == len(b) == 500
    first_diff = next((i for i, (x, y) in enumerate(zip(a, b, strict=True)) if x != y), None)
    assert first_diff is None, f"runs differ from cycle {first_diff}"
    assert np.array_equal(qpos_a, qpos_b)
    assert np.array_equal(pose_a[0], pose_b[0]) and np.array_equal(pose_a[1], pose_b[1])


def test_different_seed_gives_different_noise_on_the_same_physics() -> None:
    states = [_run(make_driver(seed=seed), 0.5) for seed in (1, 2)]
    (a, b) = states
    # the commands do not depend on the sensors, so the physics is the same ...
    for sa, sb in zip(a, b, strict=True):
        assert np.array_equal(sa.arm.q, sb.arm.q)
        assert np.array_equal(sa.hand.inner, sb.hand.inner)
    # ... and the noise is not
    strain_a = np.array([s.strain.raw for s in a])
    strain_b = np.array([s.strain.raw for s in b])
    ft_a = np.array([s.ft.force for s in a])
    ft_b = np.array([s.ft.force for s in b])
    assert np.mean(strain_a != strain_b) > 0.5
    assert np.mean(np.any(ft_a != ft_b, axis=1)) > 0.9
    # both noises are small: a few counts, below 0.1 N
    assert abs(np.mean(strain_a - strain_b)) < 1.0 and np.std(strain_a - strain_b) < 5
    assert np.std(ft_a - ft_b) < 0.2


# ------------------------------------------------------ perception error


def test_reset_trial_perception_error_matches_the_real_system() -> None:
    d = make_driver(active=False, object="maglite")
    names = ["maglite", "screwdriver", "hammer"]
    pos_err, rot_err = [], []
    for seed in range(24):
        name = names[seed % len(names)]
        trial = d.reset_trial(name, seed=seed)
        assert trial["object"] == name
        true_p, true_q = np.array(trial["true"]["pos"]), np.array(trial["true"]["quat"])
        per_p, per_q = np.array(trial["perceived"]["pos"]), np.array(trial["perceived"]["quat"])
        p, q = d.object_pose()
        np.testing.assert_allclose(true_p, p)
        np.testing.assert_allclose(true_q, q)
        pos_err.append(float(np.linalg.norm(per_p - true_p)))
        rot_err.append(quat_angle_deg(per_q, true_q))
        assert np.linalg.norm(per_q) == pytest.approx(1.0)
    print(f"position error {min(pos_err) * 100:.2f}..{max(pos_err) * 100:.2f} cm, "
          f"orientation error {min(rot_err):.2f}..{max(rot_err):.2f} deg")
    assert all(0.01 - 1e-9 <= e <= 0.02 + 1e-9 for e in pos_err)
    assert all(5 - 1e-6 <= e <= 10 + 1e-6 for e in rot_err)
    # spread over the ranges, not stuck at one end
    assert np.ptp(pos_err) > 0.005 and np.ptp(rot_err) > 2.5
    # the same seed draws the same trial
    again = d.reset_trial(names[5 % 3], seed=5)
    first = make_driver(active=False, object=names[5 % 3]).reset_trial(names[5 % 3], seed=5)
    assert again["perceived"] == first["perceived"] and again["true"] == first["true"]


def test_surface_error_moves_and_tilts_only_the_perceived_surface() -> None:
    d = make_driver(active=False, object="maglite")
    plain = d.reset_trial("maglite", seed=3, perception_error={"surface_height_m": [0, 0]})
    err = {"position_m": [0.01, 0.02], "orientation_deg": [5, 10],
           "surface_height_m": [0.004, 0.005], "surface_tilt_deg": [6, 8]}
    tilted = d.reset_trial("maglite", seed=3, perception_error=err)
    # the object and its perceived pose are the same trial: only the surface differs
    assert tilted["true"] == plain["true"] and tilted["perceived"] == plain["perceived"]
    n0, n1 = np.array(plain["surface"]["normal"]), np.array(tilted["surface"]["normal"])
    angle = math.degrees(math.acos(np.clip(n0 @ n1, -1, 1)))
    assert 6 - 1e-6 <= angle <= 8 + 1e-6
    assert np.linalg.norm(n1) == pytest.approx(1.0)
    dz = tilted["surface"]["point"][2] - plain["surface"]["point"][2]
    assert 0.004 - 1e-9 <= abs(dz) <= 0.005 + 1e-9
    with pytest.raises(ValueError, match="surface_tilt_deg"):
        d.reset_trial("maglite", seed=3, perception_error={"surface_tilt_deg": [0, 30]})


def test_perceive_looks_again_at_the_object_where_it_is_now() -> None:
    d = make_driver(active=False, object="screwdriver")
    with pytest.raises(ConfigurationError, match="no trial"):
        d.perceive()
    trial = d.reset_trial("screwdriver", seed=8)
    first = d.perceive()
    d.data.qpos[d._obj_qadr] += 0.03  # the object pushed 3 cm along x (as a failed grasp may)
    mujoco.mj_forward(d.model, d.data)
    moved = d.perceive()
    assert (first["look"], moved["look"]) == (1, 2) and "true" not in moved
    true_now = np.array(d.object_pose()[0])
    err = np.linalg.norm(np.array(moved["perceived"]["pos"]) - true_now)
    assert 0.01 - 1e-9 <= err <= 0.02 + 1e-9  # of the object where it is now, with the trial's error
    assert first["perceived"] != trial["perceived"]  # a fresh draw
    # looking does not change the trial's own draws; the same seed gives the same looks
    again = make_driver(active=False, object="screwdriver")
    assert again.reset_trial("screwdriver", seed=8)["perceived"] == trial["perceived"]
    assert again.perceive()["perceived"] == first["perceived"]


def test_a_look_sees_the_table_not_the_rolled_objects_up_axis() -> None:
    """A pen rolled about its long axis by a failed grasp: the look's surface normal is
    the table's, off by the orientation error only (it was the pen's up axis, 75 deg off)."""
    d = make_driver(active=False, object="pen")
    d.reset_trial("pen", seed=4)
    qa = d._obj_qadr
    q = d.data.qpos[qa + 3:qa + 7].copy()
    body_x = np.zeros(9)
    mujoco.mju_quat2Mat(body_x, q)
    axis = body_x.reshape(3, 3)[:, 0]  # the pen's long axis (its frame's x lies along it)
    roll = np.array([math.cos(math.radians(37.5)), *(math.sin(math.radians(37.5)) * axis)])
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, roll, q)
    d.data.qpos[qa + 3:qa + 7] = out
    mujoco.mj_forward(d.model, d.data)
    up = np.zeros(9)
    mujoco.mju_quat2Mat(up, np.array(d.object_pose()[1]))
    assert math.degrees(math.acos(np.clip(up.reshape(3, 3)[:, 2] @ [0, 0, 1], -1, 1))) > 70
    for _ in range(d.max_looks):
        n = np.array(d.perceive()["surface"]["normal"])
        angle = math.degrees(math.acos(np.clip(n @ [0, 0, 1], -1, 1)))
        assert angle <= 10 + 1e-6 and np.linalg.norm(n) == pytest.approx(1.0)


# ------------------------------------------------------ bad object specs


def _pen(**part_changes) -> dict:
    part = {"type": "cylinder", "size": [0.0045, 0.07], "euler_deg": [0, 90, 0], "mass": 0.01}
    for k, v in part_changes.items():
        if v is None:
            part.pop(k)
        else:
            part[k] = v
    return {"name": "bad_pen", "parts": [part]}


@pytest.mark.parametrize(
    ("spec", "field"),
    [
        (_pen(mass=None), "mass"),
        (_pen(mass=-0.01), "mass"),
        (_pen(type="torus"), "type"),
        (_pen(size=[float("nan"), 0.07]), "size[0]"),
        (_pen(pos=[0.0, float("nan"), 0.0]), "pos[1]"),
        ({"name": "bad_pen"}, "parts"),
    ],
    ids=["missing-mass", "negative-mass", "unknown-type", "nan-size", "nan-pos", "missing-parts"],
)
def test_bad_object_spec_is_refused_before_anything_starts(
    spec: dict, field: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    built = []
    monkeypatch.setattr(driver_module, "scene_mjcf", lambda *a, **k: built.append(1) or "")
    with pytest.raises(ConfigurationError) as exc:
        SimDriver(object=spec)
    msg = str(exc.value)
    assert "bad_pen" in msg, msg
    assert field in msg, msg
    assert not built, "no scene may be built for a bad spec"


def test_good_dict_spec_builds_and_settles() -> None:
    spec = _pen()
    spec["name"] = "good_pen"
    d = make_driver(active=False, object=spec)
    d.reset_trial(seed=3)
    assert d.object_spec.name == "good_pen"
    assert d.model.body("object").mass[0] == pytest.approx(0.01)
    assert READY_HAND[3] == pytest.approx(d.read().hand.spread, abs=0.02)


@pytest.mark.parametrize(
    ("obstacles", "field"),
    [
        ([{"type": "box", "size": [0.01, 0.01], "pos": [0.5, 0, 0.2]}], "obstacles[0].size"),
        ([{"type": "box", "size": [0.01, 0.01, 0.01]}], "'pos'"),
        ([{"type": "torus", "size": [0.01], "pos": [0.5, 0, 0.2]}], "obstacles[0].type"),
        ([{"type": "sphere", "size": [float("nan")], "pos": [0.5, 0, 0.2]}], "obstacles[0].size"),
    ],
    ids=["size-length", "missing-pos", "unknown-type", "nan-size"],
)
def test_bad_obstacle_is_refused(obstacles: list, field: str) -> None:
    with pytest.raises(ConfigurationError, match=field.replace("[", r"\[").replace("]", r"\]")):
        SimDriver(obstacles=obstacles)


def test_obstacle_is_a_static_world_geom_and_attach_needs_an_object() -> None:
    ball = {"type": "sphere", "size": [0.01], "pos": [0.3, 0.2, 0.1]}
    d = make_driver(active=False, obstacles=[ball])
    g = d.model.geom("obstacle0")
    assert g.bodyid[0] == 0 and g.type[0] == 2  # mjGEOM_SPHERE, on the world body
    np.testing.assert_allclose(d.data.geom_xpos[g.id], [0.3, 0.2, 0.1])
    with pytest.raises(ConfigurationError):
        d.attach_object_to_hand()
