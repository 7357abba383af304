"""`sim_driver.loopback.Loopback` runs a trial in one process on the service's own
path (the driver's `DriverCore` on the lockstep clock, the same messages in the same
order): the same trial through the real processes gives the same reply, to the
last digit. So an in-process experiment (`tools/batch_trials.py`) is the service's
trial, and the service's lockstep trial does not depend on the transport."""

import numpy as np

from grasp_hal.control.engine import Engine
from grasp_hal.evaluation.trials import trial_seed
from grasp_hal.services.loopback import Loopback
from grasp_hal.sim_driver.driver import SimDriver


def test_a_pick_and_place_in_process_is_the_services(stack):
    seed = trial_seed(0, "hammer", 0)
    c = stack.client()
    c.reset(object="hammer", seed=seed)
    remote = c.run("pick_and_place", timeout=300)
    lb = Loopback(SimDriver(object="hammer"), Engine())
    lb.reset(object="hammer", seed=seed)
    local = lb.run("pick_and_place")
    assert remote["success"] == local["success"] and remote["stage"] == local["stage"], (remote, local)
    assert remote["duration_s"] == local["duration_s"]
    assert remote["metrics"].keys() == local["metrics"].keys()
    for k in ("max_strain_delta", "final_inner", "placement_error_m", "lift_height_m", "max_wrist_force_n"):
        if k in local["metrics"]:  # a trial that failed early has not measured them all
            assert np.array_equal(remote["metrics"][k], local["metrics"][k]), k
