"""pick_and_place retries a grasp the wrist says is not held.

In-process (sim driver + controller engine, the same messages as the service).
Hammer trial 6 (seed 0) with the hand centred on the centre of mass (as
before `avoid_protrusions`), 2.6 cm from the head: the perception error puts
F1 beyond the head's end face and the lift feels no payload. With `retries`
the hand puts down, opens, backs off and tries again centred off the head
(the station rule). And the launch's own choice: off the head, the cup closed."""

import numpy as np
import pytest

from grasp_hal.control.engine import Engine
from grasp_hal.evaluation.trials import trial_seed
from grasp_hal.services.loopback import Loopback
from grasp_hal.sim_driver.driver import SimDriver

#: the trials these tests pin were drawn with the simulator's exact object model
EXACT = {"model": "exact"}

SEED = trial_seed(0, "hammer", 6)
AT_COM = {"launch": {"avoid_protrusions": False}}


@pytest.fixture(scope="module")
def hammer():
    return Loopback(SimDriver(object="hammer"), Engine())


def test_without_retries_a_grasp_not_held_ends_the_trial_at_the_lift(hammer):
    hammer.reset(object="hammer", seed=SEED, perception_error=EXACT)
    reply = hammer.run("pick_and_place", {"params": {"retries": 0, **AT_COM}})
    assert not reply["success"] and reply["stage"] == "lift"
    assert reply["reason"].startswith("object not held")
    assert [a["stage"] for a in reply["metrics"]["attempts"]] == ["lift"]


def test_a_retry_backs_off_and_grasps_again_at_the_other_station(hammer):
    hammer.reset(object="hammer", seed=SEED, perception_error=EXACT)
    reply = hammer.run("pick_and_place", {"params": AT_COM})
    att = reply["metrics"]["attempts"]
    assert len(att) == 2, att
    assert att[0]["stage"] == "lift" and att[0]["station"] is False and att[1]["station"] is True
    # the second attempt launched, landed and grasped again (it got at least to the lift)
    assert att[1]["stage"] in ("lift", "transport", "release", "done"), att[1]
    assert max(reply["metrics"]["max_strain_delta"]) < 1500  # never driven into the table
    # the back-off came down to the grasp's height and opened without pushing the tips into it
    assert max(att[0]["backoff_max_strain_delta"]) < 300
    # before the retry the hand looked again: a fresh perceived pose, not the first one
    assert att[0]["looked_again"] is True
    assert att[0]["perceived_pos"] != hammer.driver.trial["perceived"]["pos"]
    # each attempt's stages are its own: the first's are kept in its entry
    assert att[0]["stages"]["lift"]["success"] is False and "launch" in reply["metrics"]["stages"]


def test_a_grasp_that_closed_on_nothing_backs_off_without_digging_the_tips_in():
    """Perceived 8 cm from where it is, the pen is not between the fingers: they
    close on nothing to 2.0 rad (the grasp of taller objects, asked for here),
    "missed it", the hand on the table. Opening to the pre-shape there would
    drive the tips 5 cm into the table; the back-off rises by the pre-shape's
    extra reach first."""
    pen = Loopback(SimDriver(object="pen"), Engine())
    pen.reset(object="pen", seed=trial_seed(0, "pen", 0),
              perception_error={"model": "exact", "position_m": [0.08, 0.08], "orientation_deg": [0.0, 0.0]})
    tall = {"push_on_contact": False, "final_inner": 2.0, "f_attract": 2.0}
    reply = pen.run("pick_and_place", {"params": {"grasp": tall, "look_again": False}})
    att = reply["metrics"]["attempts"]
    assert att[0]["stage"] == "grasp" and "missed" in att[0]["reason"]
    # a tip may brush the table as it opens (one finger reads a few hundred counts with the
    # default command latency); pushed into it, the tips would reach the 1500-count limit
    assert len(att) == 2 and max(att[0]["backoff_max_strain_delta"]) < 600


def test_a_failure_that_is_not_a_lost_grasp_is_not_retried(hammer):
    hammer.reset(object="hammer", seed=SEED, perception_error=EXACT)
    # a grasp timeout is not a lost grasp: no retry
    reply = hammer.run("pick_and_place", {"params": {"grasp": {"timeout_s": 0.5}}})
    assert not reply["success"] and reply["stage"] == "grasp" and "timeout" in reply["reason"]
    assert len(reply["metrics"]["attempts"]) == 1
    assert np.all(np.isfinite(reply["metrics"]["max_strain_delta"]))


def test_the_launch_centres_the_hand_off_a_protruding_part(hammer):
    """The hammer's head (100 mm across the 30 mm handle) is 2.6 cm from the centre of
    mass: F1/F2 would land on or beyond it. The launch centres the hand where
    F1/F2 (side by side, 33 mm either side with the 8 mm tip) and 1 cm of perception
    error stay on the handle, and cages the handle, not the head."""
    hammer.reset(object="hammer", seed=trial_seed(0, "hammer", 0), perception_error=EXACT)
    at_com = hammer.run("launch", {"params": {"avoid_protrusions": False}})
    hammer.reset(object="hammer", seed=trial_seed(0, "hammer", 0), perception_error=EXACT)
    off = hammer.run("launch", {})
    assert at_com["success"] and off["success"]
    assert at_com["metrics"]["station_cleared"] is False and off["metrics"]["station_cleared"] is True
    com_x, head_x = 0.114, 0.14  # the spec's centre of mass and the head's inner face, object frame
    assert at_com["metrics"]["station_x"] == pytest.approx(com_x, abs=1e-3)
    x = off["metrics"]["station_x"]
    assert x + 0.033 + 0.01 <= head_x + 1e-9 and x > com_x - 0.025
    assert off["metrics"]["preshape_inner"] > at_com["metrics"]["preshape_inner"]  # a narrower cage


def test_an_object_without_a_protruding_part_is_grasped_at_its_centre_of_mass():
    pipe = Loopback(SimDriver(object="pipe"), Engine())
    pipe.reset(object="pipe", seed=trial_seed(0, "pipe", 0), perception_error=EXACT)
    reply = pipe.run("launch", {})
    assert reply["success"] and reply["metrics"]["station_cleared"] is False
    assert reply["metrics"]["station_x"] == pytest.approx(0.0, abs=1e-9)


def test_off_a_protruding_part_the_hammer_is_held_under_the_strain_limit(hammer):
    """With the spread closed F1 and F2 push side by side against F3 alone (the cleared
    station off the hammer's head). Once this read 1382 counts on F3 at equal torque
    limits and under 1000 at pair_torque_scale 0.6, but that was in-process with every
    hand command sent again each tick (which restarts a stalled finger; the service
    never did): with the loopback sending as the service does, this seed reads 1146
    at 0.6 and 905 at 1.0 (governor off). What holds either way: the grasp at the
    cleared station succeeds under the limit."""
    hammer.reset(object="hammer", seed=trial_seed(0, "hammer", 0), perception_error=EXACT)
    reply = hammer.run("pick_and_place", {"params": {"retries": 0}})
    assert reply["success"], reply["reason"]
    assert reply["metrics"]["attempts"][0]["station_cleared"] is True
    assert max(reply["metrics"]["max_strain_delta"]) < 1500


def _look_primitive(ctx, raw):
    from grasp_hal.control.engine import Action, Outcome
    from grasp_hal.control.primitives.perceiving import look_again

    state = yield Action()
    before = ctx.perception["pos"].copy()
    looked, state = yield from look_again(ctx, state, 0.1)
    for _ in range(30):  # a later answer (it comes at tick 60) must not land here
        state = yield Action(xdot=np.zeros(6))
    return Outcome(True, "done", "", {"looked": looked, "moved": float(np.linalg.norm(ctx.perception["pos"] - before))})


@pytest.mark.parametrize("delay_ticks", [3, 60])
def test_a_look_replaces_the_perception_only_while_the_primitive_waits(delay_ticks):
    """look_again waits 0.1 s (50 ticks) of robot time whatever the answer's delay:
    a look that comes in time replaces the goal's perception, a later one is dropped."""
    engine = Engine(primitives={"look": _look_primitive})
    lb = Loopback(SimDriver(object="pipe"), engine)
    lb.reset(object="pipe", seed=3, perception_error=EXACT)
    pending = []
    engine.perceiver = lambda goal_id, look, seq: pending.append([delay_ticks, goal_id, look])
    tick = lb.tick

    def tick_and_deliver():
        tick()
        for p in list(pending):
            p[0] -= 1
            if p[0] == 0:
                # an answer naming another look (an earlier one's, late) is refused
                assert engine.deliver_perception(p[1], lb.driver.perceive(), p[2] + 1) is False
                engine.deliver_perception(p[1], lb.driver.perceive(), p[2])
                pending.remove(p)

    lb.tick = tick_and_deliver
    reply = lb.run("look", {})
    assert reply["success"], reply
    m = reply["metrics"]
    if delay_ticks < 50:
        assert m["looked"] is True and m["moved"] > 0.001
    else:
        assert m["looked"] is False and m["moved"] == 0.0
