"""MJCF of the WAM 7-DOF + BH8-280 written from the robot's description.

Body ``wam/linkK`` turns about the z axis of DH frame K-1; DH frame K sits in
it at Tz(d) Tx(a) Rx(alpha), marked by the site ``wam/dhK`` (``wam/dh0`` is
frame 0, in ``wam/base``). Link geometry and inertia are written in the DH
link frame through a ``<frame>``, so they read like Barrett's spec.

Hand frame (site ``hand/palm``): origin at the palm surface centre, z out of
the palm (the approach direction), x from F3 toward F1/F2. Each finger closes
by turning its inner link from the palm plane (0 rad) toward +z; the distal
link has a fixed 42 deg bend and the shape of GraspIt's CAD-derived mesh
(DISTAL_OUTLINE_MM, a convex mesh geom ``hand/Fi/tip``). The wrist F/T sensor is the site ``wam/ft`` at
the flange, in the hand's base body, so it sees everything beyond the wrist.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from grasp_hal.hal.hand import HandGeometry
from grasp_hal.robot_model.description import BASE_HEIGHT, WAM7_BH280, RobotDescription

FINGERS = ("F1", "F2", "F3")
ARM_JOINTS = tuple(f"wam/j{i}" for i in range(1, 8))
#: Contact bits: robot geoms collide with the world and objects, not with themselves.
ROBOT_CONTYPE, ROBOT_CONAFFINITY = 2, 1
WORLD_CONTYPE, WORLD_CONAFFINITY = 1, 3

#: Hand actuator gains: position servos [N m/rad], damping [N m s/rad]. The
#: dampings make both finger servos well damped (zeta ~0.9 and ~0.7 with the
#: armature below) with equal lag times (kv + joint damping) / kp = 31 ms, so the
#: distal link tracks 1/3 of the inner one while moving and does not ring after a
#: stall or breakaway, as the geared real finger does not.
INNER_KP, INNER_KV = 20.0, 0.6
DISTAL_KP, DISTAL_KV = 10.0, 0.3
SPREAD_KP, SPREAD_KV = 5.0, 0.1
FINGER_ARMATURE = 0.005  # motor rotor through the 125:1 gear
STRAIN_MAX_TORQUE = 1.0  # distal servo force range = the gauge's rating [N m]


def _f(*v: float) -> str:
    return " ".join(f"{x:.9g}" for x in v)


def _quat_rx(alpha: float) -> tuple[float, float, float, float]:
    return (math.cos(alpha / 2), math.sin(alpha / 2), 0.0, 0.0)


def _quat_rz(theta: float) -> tuple[float, float, float, float]:
    return (math.cos(theta / 2), 0.0, 0.0, math.sin(theta / 2))


@dataclass(frozen=True)
class MjcfParts:
    """Pieces of MJCF to place into a model: defaults, the robot's bodies
    (to go into ``<worldbody>``), actuators, sensors, equalities."""

    default: str
    body: str
    actuator: str
    sensor: str
    equality: str
    asset: str = ""


# Collision/visual geoms of each DH link, in the link frame:
# (type, size, fromto or pos)
_LINK_GEOMS: tuple[tuple[tuple[str, str], ...], ...] = (
    (("cylinder", 'size="0.09" fromto="0 0 -0.12 0 0 0.06"'),),  # link1: shoulder, along z0
    (("capsule", 'size="0.065" fromto="0 0 0.12 0 0 0.48"'),),  # link2: upper arm, along z2
    (("sphere", 'size="0.06" pos="0 0 0"'),),  # link3: elbow
    (("capsule", 'size="0.045" fromto="0 0 0.06 0 0 0.24"'),),  # link4: forearm, along z4
    (("sphere", 'size="0.045" pos="0 0 0"'),),  # link5: wrist
    (("cylinder", 'size="0.04" fromto="0 0 -0.02 0 0 0.02"'),),  # link6
    (("cylinder", 'size="0.035" fromto="0 0 -0.02 0 0 0"'),),  # link7: flange
)


def _arm_body(desc: RobotDescription, hand_xml: str, base_pos: tuple[float, float, float],
              base_yaw: float) -> str:
    lim = desc.limits
    out: list[str] = []
    out.append(
        f'<body name="wam/base" pos="{_f(*base_pos)}" quat="{_f(*_quat_rz(base_yaw))}">'
        f'<site name="wam/dh0" size="0.01"/>'
        f'<geom name="wam/base/g0" class="wam" type="cylinder" size="0.1" '
        f'fromto="0 0 {-BASE_HEIGHT:.6g} 0 0 -0.12"/>'
    )
    pos = (0.0, 0.0, 0.0)
    quat = (1.0, 0.0, 0.0, 0.0)
    for i, row in enumerate(desc.dh):
        k = i + 1
        rx = _quat_rx(row.alpha)
        dh_pos = (row.a, 0.0, row.d)
        com_rot = _rx(row.alpha) @ np.array(desc.coms[i])
        com = np.array(dh_pos) + com_rot
        out.append(f'<body name="wam/link{k}" pos="{_f(*pos)}" quat="{_f(*quat)}">')
        out.append(
            f'<joint name="wam/j{k}" axis="0 0 1" range="{_f(lim.lower[i], lim.upper[i])}" '
            f'armature="{desc.armature[i]:.6g}" damping="{desc.damping[i]:.6g}"/>'
        )
        out.append(
            f'<inertial pos="{_f(*com)}" quat="{_f(*rx)}" mass="{desc.masses[i]:.9g}" '
            f'diaginertia="{_f(*desc.inertias[i])}"/>'
        )
        out.append(f'<site name="wam/dh{k}" pos="{_f(*dh_pos)}" quat="{_f(*rx)}" size="0.01"/>')
        out.append(f'<frame pos="{_f(*dh_pos)}" quat="{_f(*rx)}">')
        for j, (gtype, attrs) in enumerate(_LINK_GEOMS[i]):
            out.append(f'<geom name="wam/link{k}/g{j}" class="wam" type="{gtype}" {attrs}/>')
        if k == 7:
            out.append(hand_xml)
        out.append("</frame>")
        pos, quat = dh_pos, rx
    out.append("</body>" * (len(desc.dh) + 1))
    return "\n".join(out)


def _rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


#: Outline of the distal link in the plane it closes in [mm]: (along the link from
#: the distal joint, across it toward the pad). From GraspIt's CAD-derived
#: BarrettHand mesh (graspit-simulator/graspit, models/robots/Barrett/iv/link3.iv,
#: its frame 55 mm along the link), simplified to its convex outline: a flat
#: pad 10.7 mm off the axis, the back tapering from 9 mm at the joint to 3.2 mm
#: at the tip, the end face at 55-57 mm with 1 mm chamfers, and the knuckle
#: around the joint. Each point carries the link's half-width there [mm]: 11.5
#: (23 mm wide), narrowing to 8.5 on the chamfers.
DISTAL_OUTLINE_MM: tuple[tuple[float, float, float], ...] = (
    (-10.5, -9.1, 11.5), (-10.5, 1.2, 11.5), (-10.0, 4.2, 11.5), (-1.0, 10.7, 11.5),
    (55.0, 10.7, 11.5), (56.0, 9.7, 10.5), (57.0, 7.7, 8.5), (57.0, -0.2, 8.5),
    (56.0, -2.2, 10.5), (55.0, -3.2, 11.5), (9.0, -7.4, 11.5), (-4.6, -8.6, 11.5),
)


def _distal_frame(g: HandGeometry) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors, in the distal body's frame, along the distal link (toward the
    fingertip) and across it toward the pad (the side that closes on an object)."""
    off = g.distal_offset
    return (np.array([math.cos(off), 0.0, math.sin(off)]),
            np.array([-math.sin(off), 0.0, math.cos(off)]))


def distal_vertices(g: HandGeometry) -> np.ndarray:
    """Vertices of the distal link's convex hull in the distal body's frame [m]
    (DISTAL_OUTLINE_MM, stretched along the link to ``distal_length``)."""
    u_dir, p_dir = _distal_frame(g)
    w_dir = np.array([0.0, 1.0, 0.0])
    scale = g.distal_length / (max(o[0] for o in DISTAL_OUTLINE_MM) / 1000.0)
    return np.array([(u / 1000.0 * scale) * u_dir + p / 1000.0 * p_dir + s * w / 1000.0 * w_dir
                     for u, p, w in DISTAL_OUTLINE_MM for s in (-1.0, 1.0)])


def _hand_assets(desc: RobotDescription) -> str:
    v = distal_vertices(desc.hand_geometry)
    return f'<mesh name="hand/distal" vertex="{_f(*v.reshape(-1))}"/>'


def _finger_xml(name: str, desc: RobotDescription) -> str:
    """Inner and distal bodies of a finger in its own frame (x radial out, z palm normal)."""
    g = desc.hand_geometry
    r = desc.hand_ranges
    m = desc.hand_masses
    li, ld, off = g.inner_length, g.distal_length, g.distal_offset
    u_dir, p_dir = _distal_frame(g)
    tip = tuple(ld * u_dir + g.tip_offset * p_dir)
    link_quat = _f(math.cos(-off / 2), 0, math.sin(-off / 2), 0)  # x along the link, z to the pad
    # Inner link inertia: a slender rod about its end axis; distal likewise.
    ii = m.inner * li * li / 12
    idl = m.distal * ld * ld / 12
    axis = "0 -1 0"  # turning about -y takes x (radial) toward z (the approach)
    return f"""
<body name="hand/{name}/inner">
  <joint name="hand/{name}/inner" axis="{axis}" range="{_f(*r.inner)}" armature="{FINGER_ARMATURE}" damping="0.02"/>
  <inertial pos="{_f(li / 2, 0, 0)}" mass="{m.inner}" diaginertia="{_f(ii / 20, ii, ii)}"/>
  <geom name="hand/{name}/inner/g0" class="finger" type="capsule" size="0.009" fromto="0.005 0 0 {li - 0.005:.6g} 0 0"/>
  <body name="hand/{name}/distal" pos="{li:.6g} 0 0">
    <joint name="hand/{name}/distal" axis="{axis}" range="{_f(*r.outer)}" armature="{FINGER_ARMATURE}" damping="0.01"/>
    <inertial pos="{_f(*(ld / 2 * u_dir))}" quat="{link_quat}" mass="{m.distal}" diaginertia="{_f(idl / 20, idl, idl)}"/>
    <site name="hand/{name}/strain" size="0.005"/>
    <geom name="hand/{name}/tip" class="fingertip" type="mesh" mesh="hand/distal"/>
    <site name="hand/{name}/tip" pos="{_f(*tip)}" size="0.004"/>
  </body>
</body>"""


def _hand_body(desc: RobotDescription) -> str:
    g = desc.hand_geometry
    m = desc.hand_masses
    palm_z = g.mount_offset + g.palm_offset
    kr, kl = g.knuckle_radius, g.knuckle_to_inner
    pr = g.palm_radius
    ipalm_xy = m.palm * (3 * pr * pr + g.palm_offset ** 2) / 12
    ipalm_z = m.palm * pr * pr / 2
    iknuck = m.knuckle * (kl ** 2) / 12
    parts = [
        '<body name="hand/base">',
        '<site name="wam/ft" size="0.01"/>',
        f'<inertial pos="0 0 {g.mount_offset + g.palm_offset / 2:.6g}" mass="{m.palm}" '
        f'diaginertia="{_f(ipalm_xy, ipalm_xy, ipalm_z)}"/>',
        # the F/T puck and adapter, then the palm housing
        f'<geom name="hand/ft/g0" class="wam" type="cylinder" size="0.04" '
        f'fromto="0 0 0 0 0 {g.mount_offset:.6g}" mass="0"/>',
        f'<geom name="hand/palm/g0" class="palm" type="cylinder" size="{pr}" '
        f'fromto="0 0 {g.mount_offset:.6g} 0 0 {palm_z - 0.005:.6g}" mass="0"/>',
        f'<geom name="hand/palm/pad" class="palm" type="box" size="{_f(pr * 0.9, pr * 0.7, 0.005)}" '
        f'pos="0 0 {palm_z - 0.005:.6g}" mass="0"/>',
        f'<site name="hand/palm" pos="0 0 {palm_z:.6g}" size="0.01"/>',
    ]
    # F3: fixed knuckle at -x, finger pointing out along -x.
    parts.append(
        f'<body name="hand/F3/knuckle" pos="{_f(-kr, 0, palm_z)}" quat="{_f(*_quat_rz(math.pi))}">'
        f'<geom name="hand/F3/knuckle/g0" class="palm" type="box" size="{_f(kl / 2, 0.012, 0.01)}" '
        f'pos="{kl / 2:.6g} 0 0" mass="0"/>'
        f'<body name="hand/F3/base" pos="{kl:.6g} 0 0">{_finger_xml("F3", desc)}</body></body>'
    )
    # F1 and F2: spread pivots at +x, +-y; they turn symmetrically by SPREAD.
    for name, y, sign in (("F1", kr, 1.0), ("F2", -kr, -1.0)):
        parts.append(
            f'<body name="hand/{name}/knuckle" pos="{_f(kr, y, palm_z)}">'
            f'<joint name="hand/{name}/spread" axis="0 0 {sign:g}" range="{_f(*desc.hand_ranges.spread)}" '
            f'armature="0.002" damping="0.05"/>'
            f'<inertial pos="{kl / 2:.6g} 0 0" mass="{m.knuckle}" diaginertia="{_f(iknuck / 10, iknuck, iknuck)}"/>'
            f'<geom name="hand/{name}/knuckle/g0" class="palm" type="box" size="{_f(kl / 2, 0.012, 0.01)}" '
            f'pos="{kl / 2:.6g} 0 0" mass="0"/>'
            f'<body name="hand/{name}/base" pos="{kl:.6g} 0 0">{_finger_xml(name, desc)}</body></body>'
        )
    parts.append("</body>")
    return "\n".join(parts)


def robot_parts(
    desc: RobotDescription = WAM7_BH280,
    base_pos: tuple[float, float, float] = (0.0, 0.0, BASE_HEIGHT),
    base_yaw: float = 0.0,
) -> MjcfParts:
    """The robot's MJCF pieces, its base (DH frame 0) at `base_pos` [m], turned by `base_yaw` [rad]."""
    hand = _hand_body(desc)
    body = _arm_body(desc, hand, base_pos, base_yaw)
    default = f"""
<default class="wam">
  <geom contype="{ROBOT_CONTYPE}" conaffinity="{ROBOT_CONAFFINITY}" rgba="0.75 0.75 0.78 1" mass="0" condim="3"/>
  <default class="palm"><geom rgba="0.2 0.2 0.22 1" condim="4" friction="0.8 0.02 0.001"/></default>
  <default class="finger"><geom rgba="0.25 0.25 0.28 1" condim="4" friction="1.0 0.02 0.001" mass="0" solref="0.01 1"/></default>
  <default class="fingertip"><geom rgba="0.9 0.6 0.2 1" condim="4" friction="1.2 0.02 0.001" mass="0" solref="0.01 1"/></default>
</default>"""
    lim = desc.limits
    acts = [
        f'<motor name="wam/m{i + 1}" joint="wam/j{i + 1}" ctrllimited="true" '
        f'ctrlrange="{_f(-lim.torque[i], lim.torque[i])}"/>'
        for i in range(7)
    ]
    r = desc.hand_ranges
    for name in FINGERS:
        acts.append(
            f'<position name="hand/{name}/inner" joint="hand/{name}/inner" kp="{INNER_KP}" kv="{INNER_KV}" '
            f'forcelimited="true" forcerange="{_f(-r.finger_torque, r.finger_torque)}" ctrlrange="{_f(-0.5, r.inner[1] + 0.5)}"/>'
        )
        acts.append(
            f'<position name="hand/{name}/distal" joint="hand/{name}/distal" kp="{DISTAL_KP}" kv="{DISTAL_KV}" '
            f'forcelimited="true" forcerange="{_f(-STRAIN_MAX_TORQUE, STRAIN_MAX_TORQUE)}" ctrlrange="{_f(-0.5, r.outer[1] + 0.5)}"/>'
        )
    acts.append(
        f'<position name="hand/spread" joint="hand/F1/spread" kp="{SPREAD_KP}" kv="{SPREAD_KV}" '
        f'forcelimited="true" forcerange="{_f(-r.spread_torque, r.spread_torque)}" ctrlrange="{_f(-0.2, r.spread[1] + 0.2)}"/>'
    )
    sensors = [
        '<force name="ft/force" site="wam/ft"/>',
        '<torque name="ft/torque" site="wam/ft"/>',
    ] + [f'<torque name="hand/{n}/strain" site="hand/{n}/strain"/>' for n in FINGERS]
    equality = '<joint name="hand/spread_coupling" joint1="hand/F2/spread" joint2="hand/F1/spread" polycoef="0 1 0 0 0"/>'
    return MjcfParts(
        asset=_hand_assets(desc),
        default=default,
        body=body,
        actuator="\n".join(acts),
        sensor="\n".join(sensors),
        equality=equality,
    )


#: noslip_iterations: MuJoCo's soft contacts let an object held by friction creep
#: (the friction force needs a small slip velocity to exist): a cellphone pinched
#: at its edges slid out of the hand 1-2 s after the lift, its fingertip contact
#: forces falling from 8.6 to 4.5 N with the fingers still, where real fingertips
#: hold it. The no-slip pass removes that drift. Cellphone trials 0, 1, 4, 8, 14
#: and 22 in-process (tools/batch_trials.py; lost in the carry without it): 6/6
#: held with two iterations, 5/6 with one.
OPTION = (
    '<option timestep="{timestep}" integrator="implicitfast" cone="elliptic" impratio="10" '
    'noslip_iterations="2" gravity="0 0 -9.81"/>'
)


def robot_mjcf(desc: RobotDescription = WAM7_BH280, timestep: float = 0.001) -> str:
    """A self-contained MJCF of the arm and hand alone (no world), frame 0 at the origin."""
    p = robot_parts(desc, base_pos=(0.0, 0.0, 0.0))
    return f"""<mujoco model="wam7_bh280">
<compiler angle="radian" autolimits="true"/>
{OPTION.format(timestep=timestep)}
<default>{p.default}</default>
<asset>{p.asset}</asset>
<worldbody>
{p.body}
</worldbody>
<equality>{p.equality}</equality>
<actuator>{p.actuator}</actuator>
<sensor>{p.sensor}</sensor>
</mujoco>
"""
