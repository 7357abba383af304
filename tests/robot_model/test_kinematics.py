"""The MJCF's DH sites against a textbook forward kinematics of the DH table."""

import mujoco
import numpy as np
import pytest

from grasp_hal.hal.arm import WAM7_LIMITS
from grasp_hal.robot_model.description import WAM7_BH280, WAM7_DH, dh_forward
from grasp_hal.robot_model.mjcf import robot_mjcf


@pytest.fixture(scope="module")
def model():
    return mujoco.MjModel.from_xml_string(robot_mjcf())


def test_dh_sites_match_dh_table(model):
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    base = data.site("wam/dh0")
    for _ in range(100):
        q = rng.uniform(WAM7_LIMITS.lower, WAM7_LIMITS.upper)
        data.qpos[:7] = q
        mujoco.mj_kinematics(model, data)
        r0, p0 = base.xmat.reshape(3, 3), base.xpos
        for k, t in enumerate(dh_forward(q, WAM7_DH), start=1):
            s = data.site(f"wam/dh{k}")
            pos = r0.T @ (s.xpos - p0)
            rot = r0.T @ s.xmat.reshape(3, 3)
            assert np.linalg.norm(pos - t[:3, 3]) < 1e-3, (k, q)
            cos_angle = (np.trace(rot.T @ t[:3, :3]) - 1) / 2
            angle = np.degrees(np.arccos(np.clip(cos_angle, -1, 1)))
            assert angle < 0.1, (k, q, angle)


def test_masses_are_barretts(model):
    for k, mass in enumerate(WAM7_BH280.masses, start=1):
        assert model.body(f"wam/link{k}").mass[0] == pytest.approx(mass, abs=1e-9)
    hand = model.body("hand/base").id
    assert model.body_subtreemass[hand] == pytest.approx(WAM7_BH280.hand_masses.total, abs=1e-9)
    assert 1.05 < model.body_subtreemass[hand] < 1.15  # "about 1.1 kg in all"


def test_com_in_link_frame(model):
    data = mujoco.MjData(model)
    rng = np.random.default_rng(1)
    q = rng.uniform(WAM7_LIMITS.lower, WAM7_LIMITS.upper)
    data.qpos[:7] = q
    mujoco.mj_kinematics(model, data)
    for k, com in enumerate(WAM7_BH280.coms, start=1):
        s = data.site(f"wam/dh{k}")
        world_com = data.body(f"wam/link{k}").xipos
        local = s.xmat.reshape(3, 3).T @ (world_com - s.xpos)
        np.testing.assert_allclose(local, com, atol=1e-9)


def test_joint_limits_are_the_robots(model):
    for i in range(7):
        lo, hi = model.jnt_range[model.joint(f"wam/j{i + 1}").id]
        assert lo == pytest.approx(WAM7_LIMITS.lower[i])
        assert hi == pytest.approx(WAM7_LIMITS.upper[i])
        lo, hi = model.actuator_ctrlrange[model.actuator(f"wam/m{i + 1}").id]
        assert hi == pytest.approx(WAM7_LIMITS.torque[i]) and lo == pytest.approx(-WAM7_LIMITS.torque[i])
