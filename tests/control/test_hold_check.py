"""The lift's check for an object too light for the wrist to weigh: fingers that
close on freely past the grasp hold nothing (transport.fingers_hold_nothing)."""

from types import SimpleNamespace

import numpy as np

from control.primitives.transport import LiftParams, fingers_hold_nothing


def _state(inner):  # noqa: ANN001, ANN202
    return SimpleNamespace(robot=SimpleNamespace(hand=SimpleNamespace(inner=np.array(inner, float))))


GRASP = [1.886, 1.893, 1.833]  # marker trial 66 at the end of its grasp (F2 closed all the way)


def test_fingers_that_closed_on_freely_hold_nothing() -> None:
    # what marker trial 66 read at the end of its lift, the marker left on the table
    checked, why = fingers_hold_nothing(_state([2.135, 1.892, 2.081]), LiftParams(), GRASP, [False, True, False])
    assert checked and "F1 +0.25 rad, F3 +0.25 rad" in why and "nothing between them" in why


def test_one_finger_stopped_by_the_object_is_a_hold() -> None:
    # marker trial 1, carried: F3 stayed where the grasp left it (its distal link broke away)
    checked, why = fingers_hold_nothing(_state([2.14, 2.15, 1.894]), LiftParams(), [1.995, 2.0, 1.858],
                                        [False, False, False])
    assert checked and why == ""


def test_no_verdict_when_it_cannot_tell() -> None:
    free = _state([2.2, 2.2, 2.2])
    # all three closed all the way: a caged marker and a pen left behind read the same
    assert fingers_hold_nothing(free, LiftParams(), GRASP, [True, True, True]) == (False, "")
    # a lift on its own (no grasp before it), the check off, or a squeeze too short to tell
    assert fingers_hold_nothing(free, LiftParams(), None, None) == (False, "")
    assert fingers_hold_nothing(free, LiftParams(free_advance=0.0), GRASP, [False] * 3) == (False, "")
    assert fingers_hold_nothing(free, LiftParams(squeeze_advance=0.1), GRASP, [False] * 3) == (False, "")
