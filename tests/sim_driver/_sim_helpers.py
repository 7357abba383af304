"""Shared helpers of the sim-driver tests: build a driver, hold or move the arm
with a test-side controller, and read world quantities from MuJoCo.

The tests (not a controller) may read MuJoCo's data directly: gravity
compensation here is ``qfrc_bias`` of the arm's dofs.
"""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np

from grasp_hal.hal.arm import WAM7_KD, WAM7_KP, ArmCommand
from grasp_hal.hal.hand import HandCommand, HandMode
from grasp_hal.sim_driver.driver import SimDriver

POSITION4 = (HandMode.POSITION,) * 4


def make_driver(active: bool = True, **kw: Any) -> SimDriver:
    """A configured (and by default activated) SimDriver."""
    d = SimDriver(**kw)
    d.configure()
    if active:
        d.activate()
    return d


def hand_cmd(inner: float | tuple[float, float, float], spread: float,
             max_torque: float | None = None, max_velocity: float | None = None) -> HandCommand:
    """A POSITION command to all four motors; torque/velocity limits of the fingers
    (the spread keeps its defaults) or the HAL defaults if None."""
    inner3 = (inner,) * 3 if isinstance(inner, (int, float)) else tuple(inner)
    kw: dict[str, Any] = {}
    if max_torque is not None:
        kw["max_torque"] = np.array([max_torque] * 3 + [1.0])
    if max_velocity is not None:
        kw["max_velocity"] = np.array([max_velocity] * 3 + [4.3])
    return HandCommand(mode=POSITION4, value=np.array([*inner3, spread]), **kw)


class ArmHold:
    """Test-side arm controller: gravity compensation (MuJoCo's qfrc_bias of the
    arm dofs) plus a joint PD on `q_target`, `stiffness` times libbarrett's gains
    (the damping scaled by its square root, to keep the damping ratio)."""

    def __init__(self, driver: SimDriver, q_target: np.ndarray | None = None,
                 stiffness: float = 1.0) -> None:
        self.d = driver
        self.q_target = np.array(driver.read().arm.q if q_target is None else q_target, dtype=float)
        self.kp = WAM7_KP * stiffness
        self.kd = WAM7_KD * math.sqrt(stiffness)

    def torque(self) -> np.ndarray:
        d = self.d
        q, dq = d.data.qpos[d._arm_qadr], d.data.qvel[d._arm_vadr]
        return d.data.qfrc_bias[d._arm_vadr] + self.kp * (self.q_target - q) - self.kd * dq

    def cycle(self) -> None:
        self.d.arm.command_torque(ArmCommand(tau=self.torque()))
        self.d.cycle()

    def run(self, n: int) -> None:
        for _ in range(n):
            self.cycle()


def cycles(seconds: float, driver: SimDriver) -> int:
    return int(round(seconds / driver.control_period))


def site_in_palm(driver: SimDriver, site: str) -> np.ndarray:
    """Position of a site in the palm frame (site ``hand/palm``) [m]."""
    m, d = driver.model, driver.data
    p = m.site("hand/palm").id
    r = d.site_xmat[p].reshape(3, 3)
    return r.T @ (d.site_xpos[m.site(site).id] - d.site_xpos[p])


def body_point(driver: SimDriver, body: str, local: np.ndarray) -> np.ndarray:
    """World position of a point given in a body's frame [m]."""
    d, b = driver.data, driver.model.body(body).id
    return d.xpos[b] + d.xmat[b].reshape(3, 3) @ np.asarray(local, dtype=float)


def contacts(driver: SimDriver) -> list[tuple[str, str, float]]:
    """Active contacts as (geom1, geom2, distance)."""
    m, d = driver.model, driver.data
    return [(m.geom(c.geom1).name, m.geom(c.geom2).name, float(c.dist))
            for c in d.contact[: d.ncon]]


def quat_angle_deg(q1: np.ndarray, q2: np.ndarray) -> float:
    """Angle of the rotation between two unit quaternions [deg]."""
    dot = abs(float(np.dot(q1, q2)) / (np.linalg.norm(q1) * np.linalg.norm(q2)))
    return math.degrees(2 * math.acos(min(1.0, dot)))


def jac_site(driver: SimDriver, site: str) -> tuple[np.ndarray, np.ndarray]:
    """Translational and rotational Jacobians of a site w.r.t. the arm joints."""
    m, d = driver.model, driver.data
    jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    mujoco.mj_jacSite(m, d, jp, jr, m.site(site).id)
    return jp[:, driver._arm_vadr], jr[:, driver._arm_vadr]


def _rot_error(r: np.ndarray, r_target: np.ndarray) -> np.ndarray:
    """Small-angle rotation vector taking `r` to `r_target` (world frame)."""
    return 0.5 * sum(np.cross(r[:, i], r_target[:, i]) for i in range(3))


class PalmImpedance:
    """Test-side Cartesian impedance controller of the palm (site ``hand/palm``):
    gravity compensation (qfrc_bias) + J^T (spring-damper on the palm's position
    and orientation) + joint damping. The spring's stiffness along z sets how hard
    the hand presses when its target is below a surface."""

    def __init__(self, driver: SimDriver, k_xy: float = 3000.0, k_z: float = 400.0,
                 k_rot: float = 40.0, d_lin: float = 60.0, d_rot: float = 2.0,
                 d_joint: float = 0.5) -> None:
        self.d = driver
        m, data = driver.model, driver.data
        self.site = m.site("hand/palm").id
        self.p_target = data.site_xpos[self.site].copy()
        self.r_target = data.site_xmat[self.site].reshape(3, 3).copy()
        self.k = np.array([k_xy, k_xy, k_z])
        self.k_rot, self.d_lin, self.d_rot, self.d_joint = k_rot, d_lin, d_rot, d_joint

    def palm(self) -> tuple[np.ndarray, np.ndarray]:
        data = self.d.data
        return data.site_xpos[self.site].copy(), data.site_xmat[self.site].reshape(3, 3).copy()

    def torque(self) -> np.ndarray:
        d = self.d
        p, r = self.palm()
        jp, jr = jac_site(d, "hand/palm")
        dq = d.data.qvel[d._arm_vadr]
        force = self.k * (self.p_target - p) - self.d_lin * (jp @ dq)
        moment = self.k_rot * _rot_error(r, self.r_target) - self.d_rot * (jr @ dq)
        return (d.data.qfrc_bias[d._arm_vadr] + jp.T @ force + jr.T @ moment
                - self.d_joint * dq)

    def cycle(self) -> None:
        self.d.arm.command_torque(ArmCommand(tau=self.torque()))
        self.d.cycle()

    def run(self, n: int) -> None:
        for _ in range(n):
            self.cycle()

    def move_to(self, p_target: np.ndarray, speed: float = 0.1) -> None:
        """Ramp the target to `p_target` [m] at `speed` [m/s], cycling the driver."""
        start = self.p_target.copy()
        dist = float(np.linalg.norm(np.asarray(p_target) - start))
        n = max(1, int(math.ceil(dist / speed / self.d.control_period)))
        for k in range(1, n + 1):
            self.p_target = start + (np.asarray(p_target) - start) * k / n
            self.cycle()
