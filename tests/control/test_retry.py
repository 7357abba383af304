"""pick_and_place retries a grasp the wrist says is not held.

In-process (sim driver + controller engine, the same messages as the service).
Hammer trial 6 (seed 0): the hand centred on the centre of mass, 2.6 cm from
the head, with the perception error putting F1 beyond the head's end face;
the lift feels no payload. With `retries` the hand puts down, opens, backs off
and tries again centred off the head (the other station)."""

import numpy as np
import pytest

from control.engine import Engine
from evaluation.trials import trial_seed
from sim_driver.driver import SimDriver
from sim_driver.loopback import Loopback

SEED = trial_seed(0, "hammer", 6)


@pytest.fixture(scope="module")
def hammer():
    return Loopback(SimDriver(object="hammer"), Engine())


def test_without_retries_a_grasp_not_held_ends_the_trial_at_the_lift(hammer):
    hammer.reset(object="hammer", seed=SEED)
    reply = hammer.run("pick_and_place", {"params": {"retries": 0}})
    assert not reply["success"] and reply["stage"] == "lift"
    assert reply["reason"].startswith("object not held")
    assert [a["stage"] for a in reply["metrics"]["attempts"]] == ["lift"]


def test_a_retry_backs_off_and_grasps_again_at_the_other_station(hammer):
    hammer.reset(object="hammer", seed=SEED)
    reply = hammer.run("pick_and_place", {})
    att = reply["metrics"]["attempts"]
    assert len(att) == 2, att
    assert att[0]["stage"] == "lift" and att[0]["station"] is False and att[1]["station"] is True
    # the second attempt launched, landed and grasped again (it got at least to the lift)
    assert att[1]["stage"] in ("lift", "transport", "release", "done"), att[1]
    assert max(reply["metrics"]["max_strain_delta"]) < 1500  # never driven into the table


def test_a_failure_that_is_not_a_lost_grasp_is_not_retried(hammer):
    hammer.reset(object="hammer", seed=SEED)
    # a grasp timeout is not a lost grasp: no retry
    reply = hammer.run("pick_and_place", {"params": {"grasp": {"timeout_s": 0.5}}})
    assert not reply["success"] and reply["stage"] == "grasp" and "timeout" in reply["reason"]
    assert len(reply["metrics"]["attempts"]) == 1
    assert np.all(np.isfinite(reply["metrics"]["max_strain_delta"]))
