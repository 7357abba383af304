"""A URDF of the arm and hand, for the viewers and tools that read URDF (Foxglove,
Rerun, RViz, Pinocchio).

It is written from the compiled MJCF (`robot_model.mjcf.robot_mjcf`), so its
kinematics are the simulator's and the controller's: one URDF link per MuJoCo
body (the same names), a revolute joint per hinge with its axis and range, a
fixed joint where a body has none, and every site (``wam/dh0``..``wam/dh7``,
``wam/ft``, ``hand/palm``, the fingertips) as a massless link on a fixed joint.
Inertials are MuJoCo's (mass, COM, principal inertia and its frame). The
visuals are the collision primitives (a capsule as a cylinder; the distal
links' convex mesh as its bounding box). URDF cannot say that F2's spread
follows F1's (an equality in the MJCF); it is a `mimic` joint here.
"""

from __future__ import annotations

import math
from xml.sax.saxutils import quoteattr

import mujoco
import numpy as np

from grasp_hal.robot_model.mjcf import robot_mjcf


def _rpy(quat: np.ndarray) -> tuple[float, float, float]:
    """URDF's fixed-axis roll, pitch, yaw of a MuJoCo quaternion (w, x, y, z)."""
    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, np.asarray(quat, dtype=float))
    r = m.reshape(3, 3)
    pitch = math.asin(max(-1.0, min(1.0, -r[2, 0])))
    if abs(r[2, 0]) < 1 - 1e-12:
        roll = math.atan2(r[2, 1], r[2, 2])
        yaw = math.atan2(r[1, 0], r[0, 0])
    else:  # gimbal lock: yaw carries the rotation about z
        roll = 0.0
        yaw = math.atan2(-r[0, 1], r[1, 1])
    return roll, pitch, yaw


def _origin(pos: np.ndarray, quat: np.ndarray) -> str:
    x, y, z = (float(v) for v in pos)
    r, p, w = _rpy(quat)
    return f'<origin xyz="{x:.9g} {y:.9g} {z:.9g}" rpy="{r:.12g} {p:.12g} {w:.12g}"/>'


def _visual(m: mujoco.MjModel, g: int) -> str:
    t = m.geom_type[g]
    size = m.geom_size[g]
    if t == mujoco.mjtGeom.mjGEOM_BOX:
        shape = f'<box size="{2 * size[0]:.6g} {2 * size[1]:.6g} {2 * size[2]:.6g}"/>'
    elif t in (mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_CAPSULE):
        length = 2 * size[1] + (2 * size[0] if t == mujoco.mjtGeom.mjGEOM_CAPSULE else 0.0)
        shape = f'<cylinder radius="{size[0]:.6g}" length="{length:.6g}"/>'
    elif t == mujoco.mjtGeom.mjGEOM_SPHERE:
        shape = f'<sphere radius="{size[0]:.6g}"/>'
    elif t == mujoco.mjtGeom.mjGEOM_MESH:
        half = m.geom_aabb[g][3:]  # the mesh's box in the geom frame
        shape = f'<box size="{2 * half[0]:.6g} {2 * half[1]:.6g} {2 * half[2]:.6g}"/>'
        return (f"<visual>{_origin(m.geom_pos[g] + m.geom_aabb[g][:3], m.geom_quat[g])}"
                f"<geometry>{shape}</geometry></visual>")
    else:
        return ""
    return f"<visual>{_origin(m.geom_pos[g], m.geom_quat[g])}<geometry>{shape}</geometry></visual>"


def robot_urdf(name: str = "wam7_bh280") -> str:
    """The URDF text of the WAM with the BH-280, its root link ``wam/base`` (DH frame 0)."""
    m = mujoco.MjModel.from_xml_string(robot_mjcf())
    links: list[str] = []
    joints: list[str] = []
    for b in range(1, m.nbody):
        bname = m.body(b).name
        inertial = ""
        if m.body_mass[b] > 0:
            i = m.body_inertia[b]
            inertial = (f"<inertial>{_origin(m.body_ipos[b], m.body_iquat[b])}"
                        f'<mass value="{m.body_mass[b]:.9g}"/>'
                        f'<inertia ixx="{i[0]:.9g}" iyy="{i[1]:.9g}" izz="{i[2]:.9g}" ixy="0" ixz="0" iyz="0"/>'
                        "</inertial>")
        visuals = "".join(_visual(m, g) for g in range(m.ngeom) if m.geom_bodyid[g] == b)
        links.append(f"<link name={quoteattr(bname)}>{inertial}{visuals}</link>")
        parent = m.body_parentid[b]
        if parent == 0:
            continue  # the root
        origin = _origin(m.body_pos[b], m.body_quat[b])
        jnt = [j for j in range(m.njnt) if m.jnt_bodyid[j] == b]
        if jnt:
            j = jnt[0]
            lo, hi = m.jnt_range[j]
            ax = m.jnt_axis[j]
            mimic = ('<mimic joint="hand/F1/spread" multiplier="1" offset="0"/>'
                     if m.joint(j).name == "hand/F2/spread" else "")
            joints.append(
                f'<joint name={quoteattr(m.joint(j).name)} type="revolute">'
                f"<parent link={quoteattr(m.body(parent).name)}/><child link={quoteattr(bname)}/>{origin}"
                f'<axis xyz="{ax[0]:.9g} {ax[1]:.9g} {ax[2]:.9g}"/>'
                f'<limit lower="{lo:.9g}" upper="{hi:.9g}" effort="100" velocity="10"/>{mimic}</joint>')
        else:
            joints.append(f'<joint name={quoteattr(bname + "_fixed")} type="fixed">'
                          f"<parent link={quoteattr(m.body(parent).name)}/><child link={quoteattr(bname)}/>"
                          f"{origin}</joint>")
    for s in range(m.nsite):
        sname = m.site(s).name
        if sname == m.body(m.site_bodyid[s]).name:
            continue
        links.append(f"<link name={quoteattr(sname)}/>")
        joints.append(f'<joint name={quoteattr(sname + "_site")} type="fixed">'
                      f"<parent link={quoteattr(m.body(m.site_bodyid[s]).name)}/><child link={quoteattr(sname)}/>"
                      f"{_origin(m.site_pos[s], m.site_quat[s])}</joint>")
    body = "\n  ".join(links + joints)
    return f'<?xml version="1.0"?>\n<robot name="{name}">\n  {body}\n</robot>\n'
