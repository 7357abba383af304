"""The robot's own model: arm and hand only, no world (the controller's and the
driver's joint servo's).

Built from the same description as the simulated robot, it would serve the
real WAM unchanged: it knows the kinematics (DH), the dynamics (Barrett's mass
properties) and the hand's geometry, and is set from measured joint angles.
Frames are the robot base frame (DH frame 0).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from grasp_hal.hal.hand import HandState
from grasp_hal.robot_model.mjcf import FINGERS, robot_mjcf


@dataclass
class HandPose:
    pos: np.ndarray  # palm centre [m], base frame
    rot: np.ndarray  # 3x3, columns = palm x, y, z (z out of the palm)


class RobotModel:
    """Kinematics and dynamics of the arm + hand at the measured configuration."""

    def __init__(self) -> None:
        self.model = mujoco.MjModel.from_xml_string(robot_mjcf())
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.arm_q = np.array([m.jnt_qposadr[m.joint(f"wam/j{i}").id] for i in range(1, 8)])
        self.arm_v = np.array([m.jnt_dofadr[m.joint(f"wam/j{i}").id] for i in range(1, 8)])
        self.inner_q = np.array([m.jnt_qposadr[m.joint(f"hand/{f}/inner").id] for f in FINGERS])
        self.distal_q = np.array([m.jnt_qposadr[m.joint(f"hand/{f}/distal").id] for f in FINGERS])
        self.spread_q = np.array([m.jnt_qposadr[m.joint(f"hand/{f}/spread").id] for f in ("F1", "F2")])
        self.palm = m.site("hand/palm").id
        self.ft_site = m.site("wam/ft").id
        self.tips = np.array([m.site(f"hand/{f}/tip").id for f in FINGERS])
        self._jac = np.zeros((6, m.nv))  # rows: linear (mj_jac's jacp), angular (jacr)
        self._jp = self._jac[:3]
        self._jr = self._jac[3:]
        self._M = np.zeros((m.nv, m.nv))
        self._arm_ix = np.ix_(self.arm_v, self.arm_v)
        # MjData's arrays as views taken once (each attribute access builds a new view);
        # they stay valid as long as `data`
        d = self.data
        self._qpos, self._qvel = d.qpos, d.qvel
        self._site_xpos, self._site_xmat, self._qfrc_bias = d.site_xpos, d.site_xmat, d.qfrc_bias
        self._qacc = d.qacc
        self._qfrc_id = np.zeros(m.nv)  # inverse_dynamics' result
        self._armature = m.dof_armature[self.arm_v].copy()
        self._palm_body = int(m.site_bodyid[self.palm])
        # update()'s writes: the arm's angles and velocities where they are consecutive
        # (slices), the hand's 8 joint angles in one assignment
        arm_q, arm_v = self.arm_q.tolist(), self.arm_v.tolist()
        self._arm_qsl = (slice(arm_q[0], arm_q[0] + 7) if arm_q == list(range(arm_q[0], arm_q[0] + 7))
                         else self.arm_q)
        self._arm_vsl = (slice(arm_v[0], arm_v[0] + 7) if arm_v == list(range(arm_v[0], arm_v[0] + 7))
                         else self.arm_v)
        self._hand_q = np.array([*self.inner_q.tolist(), *self.distal_q.tolist(), *self.spread_q.tolist()])
        self._n_spread = len(self.spread_q)
        # the arm's rows and columns as slices where its dofs are consecutive: a C-ordered
        # copy of a slice is the array fancy indexing makes
        self._arm_vcols = self._arm_vsl if isinstance(self._arm_vsl, slice) else None

    def _set_state(self, q: np.ndarray, dq: np.ndarray, hand: HandState | None) -> None:
        """The measured arm (and hand) configuration into the model's state."""
        self._qpos[self._arm_qsl] = q
        qvel = self._qvel
        qvel[:] = 0
        qvel[self._arm_vsl] = dq
        if hand is not None:
            self._qpos[self._hand_q] = [*hand.inner.tolist(), *hand.outer.tolist(),
                                        *[float(hand.spread)] * self._n_spread]

    def update(self, q: np.ndarray, dq: np.ndarray, hand: HandState | None = None) -> None:
        """Set the measured configuration and compute kinematics and dynamics.

        MuJoCo's position and velocity stages only (what this class reads: site
        poses, Jacobians, the mass matrix, C + g), not `mj_forward`'s actuation,
        acceleration, constraint and sensor stages: ``data``'s sensors and
        accelerations are not computed."""
        m, d = self.model, self.data
        self._set_state(q, dq, hand)
        # mj_fwdPosition's and mj_fwdVelocity's stages that make what this class reads
        # (poses, com frames, the mass matrix; com velocities, then C + g by RNE), not
        # their collision, constraint, factorisation, tendon and passive stages
        mj = mujoco
        mj.mj_kinematics(m, d)
        mj.mj_comPos(m, d)
        mj.mj_makeM(m, d)
        mj.mj_comVel(m, d)
        mj.mj_rne(m, d, 0, self._qfrc_bias)

    def inverse_dynamics(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray | None,
                         hand: HandState | None = None) -> np.ndarray:
        """M(q) ddq + C(q, dq) + g(q) for the arm joints [N m] (the hand a load), by one
        recursive Newton-Euler pass (no mass matrix built); `ddq` None is zero. It sets
        the model's configuration as `update` does, but not its mass matrix."""
        m, d = self.model, self.data
        self._set_state(q, dq, hand)
        mj = mujoco
        mj.mj_kinematics(m, d)
        mj.mj_comPos(m, d)
        mj.mj_comVel(m, d)
        out = self._qfrc_id
        if ddq is None:
            mj.mj_rne(m, d, 0, out)
        else:
            qacc = self._qacc
            qacc[:] = 0
            qacc[self._arm_vsl] = ddq
            mj.mj_rne(m, d, 1, out)
        sl = self._arm_vcols
        tau = out[sl].copy() if sl is not None else out[self.arm_v]
        if ddq is not None:  # the motors' reflected inertia, which M holds and RNE leaves out
            tau += self._armature * ddq
        return tau

    # ----- kinematics (after update)
    def palm_pose(self) -> HandPose:
        return HandPose(self._site_xpos[self.palm].copy(),
                        self._site_xmat[self.palm].reshape(3, 3).copy())

    def ft_position(self) -> np.ndarray:
        """The wrist F/T sensor's origin [m], base frame."""
        return self._site_xpos[self.ft_site].copy()

    def ft_rotation(self) -> np.ndarray:
        return self._site_xmat[self.ft_site].reshape(3, 3).copy()

    def fingertips(self) -> np.ndarray:
        """Fingertip positions [3x3], base frame (rows F1, F2, F3)."""
        return self._site_xpos[self.tips]  # a new array (fancy indexing)

    def jacobian(self, point: np.ndarray | None = None) -> np.ndarray:
        """6x7 geometric Jacobian (linear; angular) of the hand at `point` [m, base
        frame] (default the palm centre), w.r.t. the arm joints."""
        p = self._site_xpos[self.palm] if point is None else point
        mujoco.mj_jac(self.model, self.data, self._jp, self._jr, p, self._palm_body)
        sl = self._arm_vcols
        return self._jac[:, sl].copy() if sl is not None else self._jac[:, self.arm_v]  # a new array

    # ----- dynamics (after update)
    def mass_matrix(self) -> np.ndarray:
        mujoco.mj_fullM(self.model, self.data, self._M)  # MuJoCo >= 3.10 signature
        sl = self._arm_vcols
        return self._M[sl, sl].copy() if sl is not None else self._M[self._arm_ix]  # a new array

    def bias(self) -> np.ndarray:
        """C(q, dq) + g(q) for the arm joints [N m] (hand included as a load)."""
        sl = self._arm_vcols
        return self._qfrc_bias[sl].copy() if sl is not None else self._qfrc_bias[self.arm_v]  # a new array

    def gravity(self, q: np.ndarray, hand: HandState | None = None) -> np.ndarray:
        self.update(q, np.zeros(7), hand)
        return self.bias()
