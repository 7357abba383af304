"""Compliant landing from a palm tilted 5 and 10 deg off the table, about two axes."""

import math

import numpy as np
import pytest

from grasp_hal.control.engine import Engine
from grasp_hal.services.loopback import Loopback
from grasp_hal.sim_driver.driver import SimDriver


def _tilted(quat, axis, deg):
    a = math.radians(deg) / 2
    dq = np.array([math.cos(a), *(math.sin(a) * np.array(axis, float))])
    w1, x1, y1, z1 = dq
    w2, x2, y2, z2 = quat
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


@pytest.mark.parametrize("axis,deg", [((1, 0, 0), 5), ((1, 0, 0), 10), ((0, 1, 0), 5), ((0, 1, 0), 10)])
def test_landing_from_a_tilted_palm(axis, deg):
    lb = Loopback(SimDriver(object="pipe"), Engine())
    exact = {"model": "exact", "position_m": [0, 0], "orientation_deg": [0, 0]}
    trial = lb.reset(object="pipe", seed=3, perception_error=exact)
    per = lb.engine.perception
    q = _tilted(np.array(trial["true"]["quat"]), axis, deg)
    from grasp_hal.control.perception import parse_perception

    lb.engine.perception = parse_perception({"perceived": {"pos": per["pos"].tolist(), "quat": q.tolist()},
                                             "spec": trial["spec"]})
    assert lb.run("launch", {})["success"]
    pose = lb.engine.robot.palm_pose()
    tilt = math.degrees(math.acos(-pose.rot[2, 2]))
    assert tilt == pytest.approx(deg, abs=1.5)  # the palm really starts tilted off the table
    reply = lb.run("land", {})
    assert reply["success"], reply
    assert sorted(reply["metrics"]["touch_order"]) == ["F1", "F2", "F3"]
    assert max(reply["metrics"]["max_strain_delta"]) < 800  # the default strain limit
    strain = np.array(lb.state().robot.strain.raw)
    assert np.all((strain > 1000) & (strain < 2800))  # libbarrett's safe range
