"""Through a real stack with the controller at 100 Hz, a fifth of the driver's 500 Hz
(the driver's joint servo carries the arm between commands), at twice the default
command latency with jitter: a joint-space step and a Cartesian move settle on every
joint, J7 included, with a bounded overshoot; the driver publishes every fifth state;
and the lockstep trial through the processes is the in-process trial to the last digit."""

from __future__ import annotations

import numpy as np
import pytest
from _service_stack import launch
from test_latency_stack import _recorded

from grasp_hal.control.engine import Engine
from grasp_hal.evaluation.trials import trial_seed
from grasp_hal.runtime.latency import DEFAULT_COMMAND_LATENCY
from grasp_hal.services.loopback import Loopback, core_config
from grasp_hal.sim_driver.driver import SimDriver

TWICE = 2 * DEFAULT_COMMAND_LATENCY
RATE = 100.0


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    s = launch(tmp_path_factory.mktemp("rate"), "--clock", "lockstep", "--object", "hammer",
               "--controller-rate", str(RATE), "--command-latency", str(TWICE), "--latency-jitter", "0.1")
    yield s
    s.stop()


def test_the_driver_publishes_every_fifth_state_and_watches_for_the_slower_controller(stack):
    st = stack.client().driver_status()
    assert st["state_every"] == 5 and st["controller_period"] == pytest.approx(0.01)
    assert st["watchdog"] == pytest.approx(0.018)  # 10 ms + the four periods between commands


def test_a_joint_step_settles_on_every_joint_with_the_controller_at_100_hz(stack):
    c = stack.client()
    c.reset(object="hammer", seed=3)
    q0 = np.array(c.driver_status()["q"])
    goal = q0 + np.array([0.15, -0.1, 0.15, 0.2, 0.25, -0.25, 0.4])  # J7 the largest step
    reply, t, q, dq = _recorded(c, "joints", {"q": goal.tolist(), "speed": 0.6})
    assert reply["success"], reply
    assert np.allclose(np.diff(np.unique(t)), 0.01)  # the states the controller got (a re-sent one once)
    step = goal - q0
    over = np.max((q - goal) * np.sign(step), axis=0)
    assert (over < 0.1 * np.abs(step) + 0.005).all(), over  # under 10 % of the step per joint
    late = t > t[-1] - 0.5
    assert np.abs(q[late] - goal).max() < 0.01, np.abs(q[late] - goal).max(axis=0)
    assert np.abs(dq[late]).max() < 0.05, np.abs(dq[late]).max(axis=0)
    st = c.driver_status()
    assert st["mode"] == "active" and st["missed"] == 0, st


def test_a_cartesian_move_settles_with_the_controller_at_100_hz(stack):
    c = stack.client()
    c.reset(object="hammer", seed=5)
    reply, t, q, dq = _recorded(c, "move", {"pos": [0.5, -0.1, 0.05], "speed": 0.25})
    assert reply["success"], reply
    assert reply["metrics"]["position_error_m"] < 0.006
    late = t > t[-1] - 0.5
    assert np.abs(q[late] - q[-1]).max() < 0.005, np.abs(q[late] - q[-1]).max(axis=0)
    assert np.abs(dq[late]).max() < 0.05, np.abs(dq[late]).max(axis=0)
    assert np.abs(dq).max() < 2.0


def test_the_lockstep_trial_at_100_hz_is_the_in_process_trial(stack):
    seed = trial_seed(0, "hammer", 2)
    c = stack.client()
    c.reset(object="hammer", seed=seed)
    remote = c.run("pick_and_place", timeout=300)
    drv = SimDriver(object="hammer")
    lb = Loopback(drv, Engine(), core_config(drv.control_period, TWICE, 0.1, RATE))
    lb.reset(object="hammer", seed=seed)
    local = lb.run("pick_and_place")
    assert remote["success"] == local["success"] and remote["stage"] == local["stage"], (remote, local)
    assert remote["duration_s"] == local["duration_s"]
    for k in ("max_strain_delta", "final_inner", "placement_error_m", "lift_height_m", "max_wrist_force_n"):
        assert np.array_equal(remote["metrics"][k], local["metrics"][k]), k
