"""The hold's finger goals are in motor units (HandState.motor_position): after a TorqueSwitch breakaway the
motor has turned past the inner angle, and a goal computed from the inner angle
would open the distal links (it did: the phone and the hammer slipped out in the
carry). Checked against the sim hand's own clutch model."""

import numpy as np
import pytest

from grasp_hal.control.primitives.transport import squeeze
from grasp_hal.hal.hand import FingerStatus, HandCommand, HandMode, HandState
from grasp_hal.sim_driver.hand_model import BREAKAWAY_GAIN, HandModel

#: the trials these tests pin were drawn with the simulator's exact object model
EXACT = {"model": "exact"}


def _hand(inner, outer, breakaway):
    return HandState(inner=np.array(inner), outer=np.array(outer), spread=0.0,
                     status=(FingerStatus.STALLED,) * 3 + (FingerStatus.REACHED,), breakaway=tuple(breakaway))


def test_before_breakaway_the_motor_is_at_the_inner_angle():
    h = _hand([1.2, 1.5, 0.3], [0.4, 0.5, 0.1], [False] * 3)
    assert h.motor_position() == pytest.approx([1.2, 1.5, 0.3])


def test_after_breakaway_the_motor_is_past_it_by_the_distals_advance():
    # broke away at inner 1.5 (distal 0.5 coupled); the distal went on to 0.8:
    # the motor turned 0.3 / (125 / 93.75) further
    h = _hand([1.5, 1.5, 1.5], [0.8, 0.5, 0.8], [True, False, True])
    m = h.motor_position()
    assert m[0] == pytest.approx(1.5 + 0.3 / BREAKAWAY_GAIN) and m[1] == pytest.approx(1.5)


def test_the_sim_clutch_puts_the_distal_where_the_motor_position_says():
    """Inverse of the sim hand's own model: drive a motor past breakaway, read the
    joints back through motor_position."""
    model = HandModel()
    b, setpoint = 1.4, 1.6  # the distal short of its 48 deg stop
    model.breakaway[0], model.break_at[0] = True, b
    model.motors[0].setpoint = setpoint
    inner_t, distal_t = model._finger_targets(0, model.motors[0], b, 0.0, 0.0)
    h = _hand([inner_t, 1.0, 1.0], [distal_t, 1.0 / 3, 1.0 / 3], [True, False, False])
    assert h.motor_position()[0] == pytest.approx(setpoint)


def test_the_hold_never_opens_a_finger_that_broke_away():
    """The old bug: goals from the inner angles (1.5 + 0.25) lay behind motors that
    had turned past them (F1 and F3 here), which opens their distal links."""
    h = _hand([1.5, 1.5, 1.5], [0.84, 0.5, 0.84], [True, False, True])
    state = type("S", (), {"robot": type("R", (), {"hand": h})()})()
    cmd: HandCommand = squeeze(state, 1.5, 0.25)  # no remembered grasp: from the hand now
    assert cmd.mode[0] == HandMode.POSITION
    goals = np.asarray(cmd.value[:3])
    assert goals[0] > 1.5 + 0.25 + 0.1 and goals[2] > 1.5 + 0.25 + 0.1  # past the motors, not the inner angles
    assert goals[1] == pytest.approx(1.75)  # a finger that did not break away: inner + advance
    assert np.all(goals > h.motor_position())  # closing on every finger


def test_holding_the_hand_where_it_is_keeps_the_motors_of_broken_away_fingers():
    """HandCommand.hold (the engine's command while the driver is not active, and the
    command a primitive stopped at a limit leaves): at the motors, not the inner angles."""
    h = _hand([1.5, 1.5, 1.5], [0.84, 0.5, 0.84], [True, False, True])
    goals = np.asarray(HandCommand.hold(h).value[:3])
    np.testing.assert_allclose(goals, h.motor_position())
    assert goals[0] > 1.5 + 0.1 and goals[1] == pytest.approx(1.5)


def test_a_grasp_stopped_at_its_strain_limit_leaves_the_fingers_where_they_are():
    """A grasp aborted at its strain limit must not leave the fingers driving on toward
    their goals (the command a goal leaves is the one the hand keeps): a limit of 200
    counts stops the pipe's grasp while the fingers close; half a second later they
    have not moved on."""
    from grasp_hal.control.engine import Engine
    from grasp_hal.evaluation.trials import trial_seed
    from grasp_hal.services.loopback import Loopback
    from grasp_hal.sim_driver.driver import SimDriver

    lb = Loopback(SimDriver(object="pipe"), Engine())
    lb.reset(object="pipe", seed=trial_seed(0, "pipe", 0), perception_error=EXACT)
    reply = lb.run("pick_and_place", {"params": {"retries": 0, "grasp": {"strain_limit": 200}}})
    assert reply["stage"] == "grasp" and "strain above limit" in reply["reason"], reply["reason"]
    before = lb.driver.read().hand.motor_position()
    for _ in range(250):
        lb.tick()
    after = lb.driver.read().hand.motor_position()
    assert np.max(np.abs(after - before)) < 0.02, (before, after)


def test_a_cellphone_held_by_its_edges_does_not_creep_out_of_the_hand():
    """In-process, a cellphone held by its edges after the lift (trial 2; trial 0
    with the earlier ball fingertips): the phone used to creep out of the
    fingertips (MuJoCo's soft friction needs a slip velocity; the contact forces
    fell from 8.6 to 4.5 N in 2 s with the fingers still) and fell 0.3 s into the
    transport. With the no-slip pass (robot_model/mjcf.py) it is carried and set
    down where it was carried."""
    from grasp_hal.control.engine import Engine
    from grasp_hal.evaluation.trials import DEFAULT_OFFSET, PLACE_TOLERANCE_M, REST_TOLERANCE_M, trial_seed
    from grasp_hal.services.loopback import Loopback
    from grasp_hal.sim_driver.driver import SimDriver

    lb = Loopback(SimDriver(object="cellphone"), Engine())
    trial = lb.reset(object="cellphone", seed=trial_seed(0, "cellphone", 2), perception_error=EXACT)
    start = np.array(trial["true"]["pos"])
    reply = lb.run("pick_and_place", {"params": {"retries": 0}})
    assert reply["success"], f"{reply['stage']}: {reply['reason']}"
    moved = lb.driver.object_pose()[0] - start  # the truth, to score: never seen by the controller
    err = float(np.linalg.norm(moved[:2] - np.array(DEFAULT_OFFSET)[:2]))
    assert err < PLACE_TOLERANCE_M and abs(moved[2]) < REST_TOLERANCE_M, (err, moved)


def test_the_hold_does_not_drive_on_a_finger_that_closed_all_the_way():
    """A finger the grasp closed to its last goal, blocked by nothing, is not on the
    object: driven on it presses into the other fingers (Maglite trial 41 through the
    service: F3's gauge from 850 to 1500 counts at once as the lift began)."""
    h = _hand([2.0, 1.6, 2.0], [0.66, 0.53, 0.66], [False] * 3)
    state = type("S", (), {"robot": type("R", (), {"hand": h})()})()
    cmd = squeeze(state, 1.5, 0.25, grasp_motor=np.array([2.0, 1.6, 2.0]), closed=np.array([True, False, True]))
    assert np.asarray(cmd.value[:3]) == pytest.approx([2.0, 1.85, 2.0])
    assert np.asarray(squeeze(state, 1.5, 0.25, grasp_motor=np.array([2.0, 1.6, 2.0])).value[:3]) == \
        pytest.approx([2.25, 1.85, 2.25])  # without the mask: all driven on


def test_the_transport_does_not_restart_a_finger_that_stalled_on_the_object():
    """The lift's hold left F1 stalled on the object short of its goal; the
    transport's hold, sent again as it was, would start F1's move again (OWD: a new
    goal), and its servo lead would build into the object (the Maglite's trial 96:
    F3 broke away, its gauge past the strain limit). held_where_stalled keeps it
    where it stalled; the other fingers get the hold's goals."""
    from grasp_hal.control.primitives.fingers import held_where_stalled
    from grasp_hal.control.primitives.transport import TransportParams

    assert TransportParams().restart_stalled is False
    model = HandModel()
    model.reset(np.array([1.5, 1.5, 1.5]), 0.0)
    h = HandState(inner=np.array([1.5, 1.5, 1.5]), outer=np.array([0.5, 0.5, 0.5]), spread=0.0,
                  status=(FingerStatus.STALLED, FingerStatus.REACHED, FingerStatus.REACHED, FingerStatus.REACHED),
                  breakaway=(False, False, False))
    state = type("S", (), {"robot": type("R", (), {"hand": h})()})()
    hold = squeeze(state, 1.5, 0.25, grasp_motor=np.array([1.5, 1.5, 1.5]))
    for i, m in enumerate(model.motors[:3]):  # the lift's hold: F1 stalled at 1.5, F2, F3 at their goals
        m.mode, m.goal, m.setpoint = HandMode.POSITION, (1.5 if i == 0 else 1.75), 1.5
        m.status = h.status[i]
    model.command(held_where_stalled(hold, state))
    assert model.motors[0].status == FingerStatus.STALLED and model.motors[0].goal == pytest.approx(1.5)
    assert model.motors[1].goal == pytest.approx(1.75)
    model.command(hold)  # sent again as it was: F1 moves again
    assert model.motors[0].status == FingerStatus.MOVING and model.motors[0].goal == pytest.approx(1.75)
