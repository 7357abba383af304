"""Eq. 1 and Eq. 2 checked numerically on the controller's own robot model."""

import subprocess
import sys

import mujoco
import numpy as np
import pytest

from grasp_hal.control.engine import Action, Engine, Outcome
from grasp_hal.control.osc import OperationalSpaceController
from grasp_hal.hal.arm import WAM7_LIMITS
from grasp_hal.robot_model.dynamics import RobotModel
from grasp_hal.services.loopback import Loopback
from grasp_hal.sim_driver.driver import READY_Q, SimDriver


def _rotvec(r):
    angle = np.arccos(np.clip((np.trace(r) - 1) / 2, -1, 1))
    if angle < 1e-12:
        return np.zeros(3)
    return angle / (2 * np.sin(angle)) * np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])


def test_jacobian_matches_finite_differences():
    robot = RobotModel()
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.uniform(WAM7_LIMITS.lower + 0.2, WAM7_LIMITS.upper - 0.2)
        robot.update(q, np.zeros(7))
        J = robot.jacobian()
        p0 = robot.palm_pose()
        eps = 1e-6
        for i in range(7):
            dq = np.zeros(7)
            dq[i] = eps
            robot.update(q + dq, np.zeros(7))
            p1 = robot.palm_pose()
            lin = (p1.pos - p0.pos) / eps
            ang = _rotvec(p1.rot @ p0.rot.T) / eps
            np.testing.assert_allclose(J[:3, i], lin, atol=1e-5)
            np.testing.assert_allclose(J[3:, i], ang, atol=1e-5)
        robot.update(q, np.zeros(7))


def test_null_space_term_does_not_move_the_hand():
    robot = RobotModel()
    osc = OperationalSpaceController(robot)
    rng = np.random.default_rng(4)
    for _ in range(20):
        q = rng.uniform(WAM7_LIMITS.lower + 0.3, WAM7_LIMITS.upper - 0.3)
        robot.update(q, np.zeros(7))
        J = robot.jacobian()
        xdot = rng.normal(size=6) * 0.05
        with_null = osc.joint_velocity(q, xdot)
        osc.gains.null_gain = 0.0
        without = osc.joint_velocity(q, xdot)
        osc.gains.null_gain = 0.5
        if np.max(np.abs(with_null) / osc.gains.max_joint_speed) < 0.99:  # not speed-capped
            np.testing.assert_allclose(J @ with_null, J @ without, atol=2e-3 * np.linalg.norm(xdot) + 1e-6)
            assert not np.allclose(with_null, without)  # the term is really there


def test_mass_matrix_and_gravity_are_the_robots():
    """Eq. 2's M and g from the controller's model equal a direct computation on the sim model."""
    robot = RobotModel()
    drv = SimDriver()
    drv.configure()
    m, d = drv.model, drv.data
    q = READY_Q + 0.1
    robot.update(q, np.zeros(7), drv.read().hand)
    d.qpos[drv._arm_qadr] = q
    d.qvel[:] = 0
    mujoco.mj_forward(m, d)
    full = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, full)
    idx = drv._arm_vadr
    np.testing.assert_allclose(robot.mass_matrix(), full[np.ix_(idx, idx)], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(robot.bias(), d.qfrc_bias[idx], rtol=1e-6, atol=1e-6)


def _constant_screw(xdot, seconds):
    def prim(ctx, raw):
        state = yield Action()
        t0 = state.robot.t
        while state.robot.t - t0 < seconds:
            state = yield Action(xdot=np.array(xdot))
        return Outcome(True, "done")

    return prim


@pytest.mark.parametrize("xdot", [(0.05, 0.0, 0.0, 0.0, 0.0, 0.0), (0.0, 0.03, -0.03, 0.0, 0.0, 0.2),
                                  (0.0, 0.0, 0.0, 0.15, -0.1, 0.0)])
def test_hand_velocity_screw_is_tracked_within_5_percent(xdot):
    drv = SimDriver()
    lb = Loopback(drv, Engine({"screw": _constant_screw(xdot, 1.2)}))
    samples = []
    lb.arm()
    lb.tick()
    goal = lb.engine.start("screw", {})
    site = drv.model.site("hand/palm").id
    body = drv.model.site_bodyid[site]
    vel = np.zeros(6)
    while lb.engine.result(goal) is None:
        lb.tick()
        if drv.time() > 0.6:
            mujoco.mj_objectVelocity(drv.model, drv.data, mujoco.mjtObj.mjOBJ_SITE, site, vel, 0)
            samples.append(np.concatenate([vel[3:], vel[:3]]))
    assert body >= 0
    mean = np.mean(samples, axis=0)
    target = np.array(xdot)
    assert np.linalg.norm(mean - target) <= 0.05 * np.linalg.norm(target), (mean, target)


def test_controller_does_not_import_the_simulator():
    code = ("import sys, control.engine, control.primitives, services.controller_node\n"
            "bad = [m for m in sys.modules if m.startswith('sim_driver')]\n"
            "assert not bad, bad\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr


def test_a_joint_at_its_limit_is_weighted_out_and_the_others_keep_the_task():
    """Weighted least norm inside OscGains.limit_band, null-space term included: a
    task that drives J6 into its upper limit does not move it at the limit, slows
    it 1 cm before, and where the other six joints are well conditioned they keep
    the hand's velocity (the screwdriver's retry launch, trial 87, drove J6 to
    1.61 rad and the driver held the arm)."""
    robot = RobotModel()
    osc = OperationalSpaceController(robot)  # null_gain at its default
    for margin in (0.0, 0.01):
        rng = np.random.default_rng(5)
        toward = kept = 0
        for _ in range(3000):
            q = rng.uniform(WAM7_LIMITS.lower + 0.3, WAM7_LIMITS.upper - 0.3)
            q[5] = WAM7_LIMITS.upper[5] - margin
            robot.update(q, np.zeros(7))
            J = robot.jacobian()
            xdot = rng.normal(size=6) * 0.03
            osc.gains.limit_band = 0.0
            plain = osc.joint_velocity(q, xdot)
            if plain[5] < 0.05:
                continue  # not driven toward the limit
            osc.gains.limit_band = 0.15
            weighted = osc.joint_velocity(q, xdot)
            toward += 1
            if margin == 0.0:
                assert weighted[5] <= 1e-12, (plain[5], weighted[5])  # at the limit: not further
            else:
                assert weighted[5] < 0.6 * plain[5], (plain[5], weighted[5])  # 90 % of cases under 0.22x
            if np.linalg.svd(np.delete(J, 5, axis=1), compute_uv=False)[-1] > 0.1:
                np.testing.assert_allclose(J @ weighted, J @ plain, atol=0.05 * np.linalg.norm(xdot))
                kept += 1
        assert toward > 100 and kept >= 10, (toward, kept)
    q = np.array([0.0, 0.7, 0.0, 2.0, 0.0, 0.4, 0.0])  # mid-range: Eq. 1 exactly as without the band
    robot.update(q, np.zeros(7))
    xdot = np.array([0.05, 0.0, -0.02, 0.0, 0.1, 0.0])
    osc.gains.limit_band = 0.0
    plain = osc.joint_velocity(q, xdot)
    osc.gains.limit_band = 0.15
    np.testing.assert_array_equal(osc.joint_velocity(q, xdot), plain)
