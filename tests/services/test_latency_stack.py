"""Through a real stack at twice the default command latency (each command acting
two periods after its state, and with jitter one more now and then): a joint-space
step and a Cartesian move settle on every joint, J7 included, with a bounded
overshoot; and the pipelined lockstep gives the in-process trial to the last digit."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
from _service_stack import launch

from grasp_hal.control.engine import Engine
from grasp_hal.evaluation.trials import trial_seed
from grasp_hal.hal.messages import decode_state
from grasp_hal.runtime.core_config import CoreConfig
from grasp_hal.runtime.latency import DEFAULT_COMMAND_LATENCY
from grasp_hal.services.loopback import Loopback
from grasp_hal.sim_driver.driver import SimDriver

TWICE = 2 * DEFAULT_COMMAND_LATENCY


@pytest.fixture(scope="module")
def slow_stack(tmp_path_factory):
    s = launch(tmp_path_factory.mktemp("latency"), "--clock", "lockstep", "--object", "hammer",
               "--command-latency", str(TWICE), "--latency-jitter", "0.1")
    yield s
    s.stop()


def _recorded(c, primitive, params, settle_s=1.0):
    """Run a primitive, then let the controller hold the arm for `settle_s` of wall time
    (lockstep runs on meanwhile); returns the reply and the joint angles and velocities
    of every ACTIVE state from the start."""
    rows: list[tuple[float, np.ndarray, np.ndarray]] = []
    lock = threading.Lock()

    def on_state(sample):
        s = decode_state(sample.payload.to_bytes())
        if s.mode.value == "active":
            with lock:
                rows.append((s.robot.t, np.array(s.robot.arm.q), np.array(s.robot.arm.dq)))

    sub = c.subscribe("state", on_state)
    try:
        reply = c.run(primitive, params=params, timeout=120)
        time.sleep(settle_s)
    finally:
        sub.undeclare()
    with lock:
        rows.sort(key=lambda r: r[0])
        t = np.array([r[0] for r in rows])
        q = np.array([r[1] for r in rows])
        dq = np.array([r[2] for r in rows])
    return reply, t, q, dq


def test_the_stack_runs_with_the_latency_asked_for(slow_stack):
    st = slow_stack.client().driver_status()
    assert st["command_latency"] == TWICE and st["latency_ticks"] == 2 and st["latency_jitter"] == 0.1


def test_a_joint_step_settles_on_every_joint_at_twice_the_default_latency(slow_stack):
    c = slow_stack.client()
    c.reset(object="hammer", seed=3)
    q0 = np.array(c.driver_status()["q"])
    goal = q0 + np.array([0.15, -0.1, 0.15, 0.2, 0.25, -0.25, 0.4])  # J7 the largest step
    reply, t, q, dq = _recorded(c, "joints", {"q": goal.tolist(), "speed": 0.6})
    assert reply["success"], reply
    assert t[-1] - t[0] > reply["duration_s"] + 0.5  # the hold after it was recorded too
    step = goal - q0
    over = np.max((q - goal) * np.sign(step), axis=0)  # past the goal, in the step's direction
    assert (over < 0.1 * np.abs(step) + 0.005).all(), over  # under 10 % of the step per joint
    late = t > t[-1] - 0.5  # the last half second: settled, not swinging
    assert np.abs(q[late] - goal).max() < 0.01, np.abs(q[late] - goal).max(axis=0)
    assert np.abs(dq[late]).max() < 0.05, np.abs(dq[late]).max(axis=0)
    st = c.driver_status()
    assert st["mode"] == "active" and st["max_age_ticks"] <= 3


def test_a_cartesian_move_settles_at_twice_the_default_latency(slow_stack):
    c = slow_stack.client()
    c.reset(object="hammer", seed=5)
    reply, t, q, dq = _recorded(c, "move", {"pos": [0.5, -0.1, 0.05], "speed": 0.25})
    assert reply["success"], reply
    assert reply["metrics"]["position_error_m"] < 0.006
    late = t > t[-1] - 0.5
    assert np.abs(q[late] - q[-1]).max() < 0.005, np.abs(q[late] - q[-1]).max(axis=0)
    assert np.abs(dq[late]).max() < 0.05, np.abs(dq[late]).max(axis=0)
    assert np.abs(dq).max() < 2.0  # never near the driver's 2.5 rad/s trip, J7 included


def test_the_pipelined_lockstep_trial_is_the_in_process_trial(slow_stack):
    """Jittered latency through the processes (driver and controller overlapping) and
    in one process: the same trial to the last digit."""
    seed = trial_seed(0, "hammer", 2)
    c = slow_stack.client()
    c.reset(object="hammer", seed=seed)
    remote = c.run("pick_and_place", timeout=300)
    lb = Loopback(SimDriver(object="hammer"), Engine(),
                  CoreConfig(clock="lockstep", command_latency=TWICE, latency_jitter=0.1))
    lb.reset(object="hammer", seed=seed)
    local = lb.run("pick_and_place")
    assert remote["success"] == local["success"] and remote["stage"] == local["stage"], (remote, local)
    assert remote["metrics"]["attempts"] == local["metrics"]["attempts"]
    assert remote["duration_s"] == local["duration_s"]
    assert remote["metrics"].keys() == local["metrics"].keys()
    for k in ("max_strain_delta", "final_inner", "placement_error_m", "lift_height_m", "max_wrist_force_n"):
        if k in local["metrics"]:  # a trial that failed early has not measured them all
            assert np.array_equal(remote["metrics"][k], local["metrics"][k]), k
