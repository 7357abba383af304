"""The simulated distal links have the BH8-280's shape (GraspIt's CAD-derived
mesh, robot_model.mjcf.DISTAL_OUTLINE_MM): 57 mm from the distal joint to the
fingertip, a flat pad 10.7 mm off the link's axis, the back 3.2 mm off it at
the tip, 23 mm wide; and the controller's fingertip point lies on the end face."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from _sim_helpers import make_driver

from grasp_hal.control.primitives.preshape import fingertip_offset, flat_distal_inner
from grasp_hal.hal.hand import BH280_GEOMETRY
from grasp_hal.robot_model.dynamics import RobotModel
from grasp_hal.robot_model.mjcf import _distal_frame

G = BH280_GEOMETRY


def _hull_in_link(d, finger: str) -> np.ndarray:  # noqa: ANN001
    """The compiled collision mesh of `finger`'s distal link, as (along the link,
    toward the pad, across) from its joint [m]."""
    m, data = d.model, d.data
    mujoco.mj_kinematics(m, data)
    g = m.geom(f"hand/{finger}/tip")
    assert m.geom_type[g.id] == mujoco.mjtGeom.mjGEOM_MESH
    mid = int(m.geom_dataid[g.id])
    a, n = m.mesh_vertadr[mid], m.mesh_vertnum[mid]
    verts = m.mesh_vert[a:a + n]
    world = data.geom_xpos[g.id] + verts @ data.geom_xmat[g.id].reshape(3, 3).T
    b = m.body(f"hand/{finger}/distal").id
    local = (world - data.xpos[b]) @ data.xmat[b].reshape(3, 3)
    u, p = _distal_frame(G)
    return np.stack([local @ u, local @ p, local[:, 1]], axis=1)


@pytest.mark.parametrize("finger", ["F1", "F3"])
def test_distal_link_has_the_cad_outline(finger: str) -> None:
    hull = _hull_in_link(make_driver(active=False), finger)
    along, pad, across = hull[:, 0], hull[:, 1], hull[:, 2]
    assert along.max() == pytest.approx(0.057, abs=2e-4)
    assert pad.max() == pytest.approx(0.0107, abs=2e-4)
    tip = along >= 0.0549
    assert pad[tip].min() == pytest.approx(-0.0032, abs=2e-4)  # the back tapers to the tip
    assert np.abs(across).max() == pytest.approx(0.0115, abs=2e-4)
    assert pad.min() == pytest.approx(-0.0091, abs=2e-4)  # at the knuckle


def test_fingertip_point_is_on_the_end_face_and_the_preshape_agrees() -> None:
    """The tip site (the controller's fingertip) sits on the end face, and the
    pre-shape's closed-form fingertip matches the model's kinematics."""
    r = RobotModel()
    m, data = r.model, r.data
    u, p = _distal_frame(G)
    s = m.site("hand/F3/tip").id
    local = m.site_pos[s]
    assert float(local @ u) == pytest.approx(G.distal_length, abs=1e-6)
    assert -0.0002 < float(local @ p) < 0.0077  # the end face's span toward the pad
    for inner in (0.6, 1.2, flat_distal_inner()):
        data.qpos[r.inner_q[2]], data.qpos[r.distal_q[2]] = inner, inner / 3
        mujoco.mj_kinematics(m, data)
        R, o = data.site_xmat[r.palm].reshape(3, 3), data.site_xpos[r.palm]
        tip = R.T @ (data.site_xpos[s] - o)
        radial, depth = fingertip_offset(inner)
        assert -tip[0] == pytest.approx(radial, abs=1e-6)  # F3 points along -x of the palm
        assert tip[2] == pytest.approx(depth, abs=1e-6)
