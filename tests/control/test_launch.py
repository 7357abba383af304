"""The launch's descent to the hover pose is a guarded move.

In-process (sim driver + controller engine, the same messages as the service).
The perceived support surface lies under the perceived object, normal to its
perceived up axis; for a long object (the 33 cm hammer) the 5-10 deg tilt
error puts it centimetres below the real table at one end, and the hover pose
(fingertips 3 cm above it) below the table for one fingertip. On these seeds
the descent used to stall with F1 on the table ("could not reach the launch
pose", 12 of 100 hammer trials). The descent now stops when a strain gauge
feels the surface, backs off and hands over to the landing."""

import numpy as np
import pytest

from grasp_hal.control.engine import Engine
from grasp_hal.evaluation.trials import trial_seed
from grasp_hal.services.loopback import Loopback
from grasp_hal.sim_driver.driver import SimDriver

#: the trials these tests pin were drawn with the simulator's exact object model
EXACT = {"model": "exact"}


@pytest.fixture(scope="module")
def hammer():
    return Loopback(SimDriver(object="hammer"), Engine())


@pytest.mark.parametrize("index", [13, 30])
def test_a_surface_met_early_stops_the_descent(hammer, index):
    trial = hammer.reset(object="hammer", seed=trial_seed(0, "hammer", index), perception_error=EXACT)
    normal = np.array(trial["surface"]["normal"])
    assert np.degrees(np.arccos(normal[2])) > 5  # the perceived surface is tilted
    reply = hammer.run("launch", {})
    assert reply["success"], reply["reason"]
    m = reply["metrics"]
    assert m["launch_guarded"] is True
    assert max(m["max_strain_delta"]) < 800  # the landing's strain limit: not driven into the table
    # it backed off: no finger touches the table when the landing takes over (the truth,
    # read here only to check)
    m_, d = hammer.driver.model, hammer.driver.data
    touching = {(m_.geom(c.geom1).name, m_.geom(c.geom2).name) for c in d.contact[:d.ncon]}
    assert not [p for p in touching if "table" in p and any(n.startswith("hand/") for n in p)], touching


def test_a_clear_descent_is_not_guarded(hammer):
    hammer.reset(object="hammer", seed=trial_seed(0, "hammer", 0), perception_error=EXACT)
    reply = hammer.run("launch", {})
    assert reply["success"] and reply["metrics"]["launch_guarded"] is False
