"""The simulated object's true state: its pose, its weld to the hand, and the trial's
truth for scoring, never the controller's."""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from grasp_hal.hal.errors import ConfigurationError
from grasp_hal.sim_driver.scene import OBJECT_BODY, PAYLOAD_WELD, ROBOT_BASE


class ObjectState:
    """The object's truth in `SimDriver` (a base of it, over the driver's MuJoCo data)."""

    #: the object's clearance over the table is sampled every this many periods (20 ms
    #: at the WAM's 2 ms: a lift at 0.1 m/s rises 2 mm between samples)
    TRUTH_EVERY = 10
    #: the clearance at which the object counts as lifted clear (trials.LIFT_CLEARANCE_M)
    CLEAR_M = 0.03

    def _track_truth(self) -> None:
        """Sample the object's lowest point over the table (scoring only): the highest
        clearance of the trial and, the first time it is clear, where it was under the palm."""
        t = self.truth
        assert t is not None
        t["_tick"] += 1
        if t["_tick"] % self.TRUTH_EVERY:
            return
        clear = self._clearance()
        p = self._qpos[self._obj_qadr:self._obj_qadr + 3]
        if clear > t["max_clearance_m"]:
            t["max_clearance_m"] = clear
        if clear >= self.CLEAR_M and t["liftoff_offset"] is None:
            palm = self.data.site_xpos[self.model.site("hand/palm").id]
            t["liftoff_offset"] = [float(p[0] - palm[0]), float(p[1] - palm[1])]

    def _clearance(self) -> float:
        """The object's lowest point over the table top under it [m] (truth)."""
        qa = self._obj_qadr
        p = self._qpos[qa:qa + 3]
        return float(p[2] + self.object_spec.lowest_point_z(self._qpos[qa + 3:qa + 7])
                     - self.table.height_at(float(p[0]), float(p[1])))

    def trial_truth(self) -> dict[str, Any]:
        """The trial's truth for scoring, never the controller's: the object's highest
        clearance over the table so far [m] (sampled every TRUTH_EVERY periods), the
        object's horizontal offset from the palm when it first rose CLEAR_M clear (None
        before), its clearance, speed [m/s] and spin [rad/s] now, and the looks taken.
        Empty before any trial."""
        if self.truth is None or self._obj_qadr is None:
            return {}
        va = self._obj_vadr
        v = self._qvel[va:va + 6]
        return {"max_clearance_m": max(self.truth["max_clearance_m"], self._clearance()),
                "liftoff_offset": self.truth["liftoff_offset"], "clearance_m": self._clearance(),
                "speed_mps": float(np.linalg.norm(v[:3])), "spin_radps": float(np.linalg.norm(v[3:6])),
                "looks": self._looks}

    def object_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """True object pose (position, quaternion wxyz) in the robot base frame. For scoring only."""
        if self._obj_qadr is None:
            raise ConfigurationError("sim driver: no object in the scene")
        qa = self._obj_qadr
        return self.data.qpos[qa:qa + 3] - np.array(ROBOT_BASE), self.data.qpos[qa + 3:qa + 7].copy()

    def attach_object_to_hand(self, gap: float = 0.02) -> None:
        """Sim only: put the object just below the palm (its top `gap` [m] from the
        palm surface, its z axis against the approach direction, as if lying on a
        table under the hand) and weld it to ``hand/base`` there."""
        if self._obj_qadr is None:
            raise ConfigurationError("sim driver: no object in the scene")
        m, d = self.model, self.data
        palm = m.site("hand/palm").id
        rp = d.site_xmat[palm].reshape(3, 3)
        r_obj = rp @ np.diag([1.0, -1.0, -1.0])  # turned about the palm's x: object z = -approach
        top = float(self.object_spec.bounding_box()[1][2])
        p_obj = d.site_xpos[palm] + rp[:, 2] * (gap + top)
        q_obj = np.zeros(4)
        mujoco.mju_mat2Quat(q_obj, r_obj.reshape(-1))
        qa, va = self._obj_qadr, self._obj_vadr
        d.qpos[qa:qa + 3] = p_obj
        d.qpos[qa + 3:qa + 7] = q_obj
        d.qvel[va:va + 6] = 0
        mujoco.mj_forward(m, d)
        hb = m.body("hand/base").id
        ob = m.body(OBJECT_BODY).id
        r1 = d.xmat[hb].reshape(3, 3)
        q1inv, qrel = np.zeros(4), np.zeros(4)
        mujoco.mju_negQuat(q1inv, d.xquat[hb])
        mujoco.mju_mulQuat(qrel, q1inv, d.xquat[ob])
        eq = m.equality(PAYLOAD_WELD).id
        m.eq_data[eq, 0:3] = 0.0  # anchor: the object's origin
        m.eq_data[eq, 3:6] = r1.T @ (d.xpos[ob] - d.xpos[hb])
        m.eq_data[eq, 6:10] = qrel
        d.eq_active[eq] = 1
        mujoco.mj_forward(m, d)

    def detach_object(self) -> None:
        """Sim only: release the object welded by `attach_object_to_hand`."""
        if self._obj_qadr is not None:
            self.data.eq_active[self.model.equality(PAYLOAD_WELD).id] = 0
