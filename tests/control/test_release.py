"""The compliant release sets a heavy round object down where it was carried.

In-process (sim driver + controller engine, the same messages as the service).
On these two seeds the Maglite, held tilted a few degrees after the envelop
grasp, touches the table with one end; opening the fingers at 0.8 rad/s from
there shoved it 5.5-5.8 cm along the table (it rolls), a failed placement. The
release now opens at 0.4 rad/s while it hands the object over (the first
0.8 rad), then at 0.8 rad/s."""

import numpy as np
import pytest

from grasp_hal.control.engine import Engine
from grasp_hal.evaluation.trials import DEFAULT_OFFSET, PLACE_TOLERANCE_M, REST_TOLERANCE_M, trial_seed
from grasp_hal.services.loopback import Loopback
from grasp_hal.sim_driver.driver import SimDriver

#: the trials these tests pin were drawn with the simulator's exact object model
EXACT = {"model": "exact"}


@pytest.mark.parametrize("index", [3, 10])
def test_maglite_is_set_down_where_it_was_carried(index):
    lb = Loopback(SimDriver(object="maglite"), Engine())
    trial = lb.reset(object="maglite", seed=trial_seed(0, "maglite", index), perception_error=EXACT)
    start = np.array(trial["true"]["pos"])
    reply = lb.run("pick_and_place", {})
    assert reply["success"], reply["reason"]
    # scored from the simulator's truth, which the controller never sees
    moved = lb.driver.object_pose()[0] - start
    err = float(np.linalg.norm(moved[:2] - np.array(DEFAULT_OFFSET)[:2]))
    assert err < PLACE_TOLERANCE_M and abs(moved[2]) < REST_TOLERANCE_M, (err, moved)
    rel = reply["metrics"]["stages"]["release"]
    assert rel["impact_speed_mps"] < 0.1
