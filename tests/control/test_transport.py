"""The transport moves the hand at the speed it is given and stops at the destination.

In-process (sim driver + controller engine, the same messages as the service). The
pose integral that takes up a payload's sag used to integrate a long move's whole
error and add it past the speed cap: a transport asked for 0.10 m/s ran at up to
0.2 m/s and overshot (palm_motion.move_to_pose: conditional integration)."""

import numpy as np
import pytest

from grasp_hal.control.engine import Engine
from grasp_hal.services.loopback import Loopback
from grasp_hal.sim_driver.driver import SimDriver

#: the trials these tests pin were drawn with the simulator's exact object model
EXACT = {"model": "exact"}


@pytest.mark.parametrize("speed", [0.05, 0.10])
def test_transport_keeps_to_its_speed_and_stops_at_the_destination(speed):
    lb = Loopback(SimDriver(object="pipe"), Engine())
    lb.reset(object="pipe", seed=0, perception_error=EXACT)
    d = lb.driver
    lb.arm()
    lb.tick()
    offset = np.array([0.0, 0.20, 0.0])
    start = d.data.site("hand/palm").xpos.copy()  # the robot's own palm: not the object's truth
    goal = lb.engine.start("transport", {"params": {"offset": offset.tolist(), "speed": speed}})
    window = 20  # ticks: the speed over 40 ms
    track, t0 = [start], d.time()
    while lb.engine.result(goal) is None and d.time() - t0 < 30:
        lb.tick()
        track.append(d.data.site("hand/palm").xpos.copy())
    track = np.array(track)
    vmax = float(np.max(np.linalg.norm(track[window:] - track[:-window], axis=1))) / (window * d.control_period)
    along_max = float(np.max((track - start) @ (offset / np.linalg.norm(offset))))
    reply = lb.engine.result(goal)
    assert reply is not None and reply["success"], reply
    end = d.data.site("hand/palm").xpos
    assert np.linalg.norm(end - (start + offset)) < 0.01
    assert along_max < np.linalg.norm(offset) + 0.005, f"overshot the destination by {along_max - 0.2:.3f} m"
    assert vmax < 1.15 * speed, f"palm at {vmax:.3f} m/s, asked for {speed}"


def test_transport_ramps_its_speed_up_and_records_its_series():
    """With `accel` the palm starts gently (a held object is not jerked sideways:
    cellphone trial 19 was shaken out of a two-finger grasp 0.3 s into the
    transport); the stage's time series (palm, strains, fingers) is kept."""
    lb = Loopback(SimDriver(object="pipe"), Engine())
    lb.reset(object="pipe", seed=0, perception_error=EXACT)
    d = lb.driver
    lb.arm()
    lb.tick()
    start = d.data.site("hand/palm").xpos.copy()
    accel = 0.25
    goal = lb.engine.start("transport", {"params": {"offset": [0.0, 0.15, 0.0], "accel": accel}})
    track, t0 = [start], d.time()
    while lb.engine.result(goal) is None and d.time() - t0 < 30:
        lb.tick()
        track.append(d.data.site("hand/palm").xpos.copy())
    reply = lb.engine.result(goal)
    assert reply is not None and reply["success"], reply
    track = np.array(track)
    dist = np.linalg.norm(track - start, axis=1)
    k = int(0.2 / d.control_period)  # 0.2 s in: at most accel t^2 / 2 (5 mm), with slack for the lag
    assert dist[k] < 0.5 * accel * 0.2 ** 2 + 0.003, f"{dist[k]:.4f} m after 0.2 s"
    assert np.linalg.norm(track[-1] - start - [0.0, 0.15, 0.0]) < 0.01
    s = lb.engine.series(reply["goal_id"])["transport"]
    n = len(s["t"])
    assert n > 100 and all(len(s[c]) == n for c in ("pos", "v", "strain_raw", "inner", "status"))
    assert max(s["v"][: int(0.1 / d.control_period)]) <= accel * 0.1 + 1e-6
