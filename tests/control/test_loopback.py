"""A trial in the Loopback does not depend on the trials run before it in the same
process (the reset leaves nothing of them behind: the driver's core, the hand's
pucks, the engine's hold)."""

import numpy as np

from grasp_hal.control.engine import Engine
from grasp_hal.services.loopback import Loopback
from grasp_hal.sim_driver.driver import SimDriver

#: the trials these tests pin were drawn with the simulator's exact object model
EXACT = {"model": "exact"}


def _launch(lb: Loopback, seed: int):
    lb.reset(object="maglite", seed=seed, perception_error=EXACT)
    r = lb.run("launch")
    return r, lb.driver.read()


def test_a_trial_after_another_is_the_trial_alone():
    lb = Loopback(SimDriver(object="maglite"), Engine())
    _launch(lb, 11)  # a first trial in this process
    after, robot_after = _launch(lb, 12)
    alone, robot_alone = _launch(Loopback(SimDriver(object="maglite"), Engine()), 12)
    assert after["success"] and alone["success"]
    assert after["duration_s"] == alone["duration_s"]
    for a, b in ((robot_after.arm.q, robot_alone.arm.q), (robot_after.hand.inner, robot_alone.hand.inner),
                 (robot_after.ft.force, robot_alone.ft.force), (robot_after.strain.raw, robot_alone.strain.raw)):
        assert np.array_equal(a, b)
