"""`grasp-hal model --urdf`: a URDF whose kinematics are the MJCF's. Loaded by a URDF
parser (MuJoCo's own), its frames at random joint angles match the MJCF's sites
(`wam/dh0..7`, the palm, the fingertips) within a micrometre."""

from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np

from grasp_hal.robot_model.mjcf import robot_mjcf
from grasp_hal.robot_model.urdf import robot_urdf

ROOT = Path(__file__).resolve().parents[2]
FRAMES = [f"wam/dh{k}" for k in range(8)] + ["wam/ft", "hand/palm"] + [f"hand/{f}/tip" for f in ("F1", "F2", "F3")]


def _load_urdf(text: str) -> mujoco.MjModel:
    # MuJoCo's URDF parser; keep the massless frame links as bodies of their own
    ext = '<mujoco><compiler fusestatic="false" discardvisual="true"/></mujoco>'
    head = '<robot name="wam7_bh280">'
    return mujoco.MjModel.from_xml_string(text.replace(head, head + ext, 1))


def test_the_urdf_is_well_formed_and_names_every_joint():
    root = ET.fromstring(robot_urdf())
    joints = {j.get("name"): j.get("type") for j in root.iter("joint")}
    for k in range(1, 8):
        assert joints[f"wam/j{k}"] == "revolute"
    for f in ("F1", "F2", "F3"):
        assert joints[f"hand/{f}/inner"] == joints[f"hand/{f}/distal"] == "revolute"
    links = {link.get("name") for link in root.iter("link")}
    assert set(FRAMES) <= links
    mass = sum(float(m.get("value")) for m in root.iter("mass"))
    assert abs(mass - mujoco.MjModel.from_xml_string(robot_mjcf()).body_subtreemass[0]) < 1e-6


def test_its_forward_kinematics_match_the_mjcf():
    mj = mujoco.MjModel.from_xml_string(robot_mjcf())
    ur = _load_urdf(robot_urdf())
    dm, du = mujoco.MjData(mj), mujoco.MjData(ur)
    rng = np.random.default_rng(0)
    names = [mj.joint(j).name for j in range(mj.njnt)]
    for _ in range(50):
        for n in names:
            j = mj.joint(n)
            q = rng.uniform(*mj.jnt_range[j.id])
            dm.qpos[mj.jnt_qposadr[j.id]] = q
            du.qpos[ur.jnt_qposadr[ur.joint(n).id]] = q
        mujoco.mj_kinematics(mj, dm)
        mujoco.mj_kinematics(ur, du)
        for f in FRAMES:
            p_mj = dm.site_xpos[mj.site(f).id]
            p_ur = du.xpos[ur.body(f).id]
            assert np.linalg.norm(p_mj - p_ur) < 1e-6, (f, p_mj, p_ur)
            r_mj = dm.site_xmat[mj.site(f).id].reshape(3, 3)
            r_ur = du.xmat[ur.body(f).id].reshape(3, 3)
            assert np.abs(r_mj - r_ur).max() < 1e-6, f


def test_grasp_hal_model_writes_it(tmp_path):
    out = tmp_path / "wam.urdf"
    proc = subprocess.run([sys.executable, "-m", "grasp_hal", "model", "--urdf", "--out", str(out)],
                          capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert ET.parse(out).getroot().tag == "robot"
