"""The strain governor (strain_governor.StrainGovernor, strain_governor.governed): a squeeze that loads
one finger's gauge toward its limit has every finger's torque limit lowered before
the limit, and the limit itself still stops the primitive with the fingers held.
Scripted strain, no simulator: what the governor does with what it is given."""

import numpy as np
import pytest

from grasp_hal.control.engine import Action, Outcome
from grasp_hal.control.primitives.fingers import finger_cmd
from grasp_hal.control.primitives.strain_governor import StrainGovernor, governed
from grasp_hal.hal.hand import FingerStatus, HandCommand

REF = 2048


def _state(strain, status=(FingerStatus.MOVING,) * 4, inner=(1.2, 1.2, 1.2), t=0.0):
    hand = type("H", (), {"status": status, "spread": 0.3, "inner": np.array(inner),
                          "motor_position": lambda self: np.array(inner)})()
    robot = type("R", (), {"strain": type("S", (), {"raw": tuple(strain)})(), "hand": hand, "t": t})()
    return type("St", (), {"robot": robot})()


def _squeeze(n: int):
    """A primitive that sends one closing command, then waits n ticks."""
    yield Action(hand=finger_cmd((2.0, 2.0, 2.0), 0.3, 0.4, 1.5))
    for _ in range(n):
        yield Action(xdot=np.zeros(6))
    return Outcome(True, "grasp", "", {"max_strain_delta": [1.0, 2.0, 3.0]})


def _run(gen, strains, status=(FingerStatus.MOVING,) * 4, dt=0.002, jitter=True):
    """Drive `gen` with the strain sequence, one state per `dt`, each a new reading
    (a count of noise, as the gauges have); `status` one tuple for all states or a
    function of the state's index. (hand commands sent, outcome)."""
    sent = []
    action = next(gen)
    try:
        for k, s in enumerate(strains):
            if action.hand is not None:
                sent.append(action.hand)
            st = status(k) if callable(status) else status
            noisy = [v + (k % 2 if jitter else 0) for v in s]
            action = gen.send(_state(noisy, st, t=k * dt))
    except StopIteration as stop:
        return sent, stop.value
    raise AssertionError("the primitive did not end")


def _ramp(peak: float, n_up: int, n_hold: int) -> list:
    ref = [[REF] * 3] * 10
    up = [[REF, REF, REF - peak * k / n_up] for k in range(1, n_up + 1)]
    return ref + up + [[REF, REF, REF - peak]] * n_hold


def test_below_the_soft_level_nothing_changes():
    gov = StrainGovernor(soft=1200, limit=1500)
    sent, out = _run(governed(_squeeze(60), gov, "grasp"), _ramp(900, 20, 40) + [[REF] * 3] * 5)
    assert out.success and len(sent) == 1
    assert sent[0].max_torque[:3] == pytest.approx([1.5] * 3)
    assert gov.min_scale == 1.0
    assert out.metrics["max_strain_delta"][2] == pytest.approx(900, abs=1)


def test_above_the_soft_level_every_finger_torque_comes_down_and_the_spread_does_not():
    gov = StrainGovernor(soft=1200, limit=1500, rate=15.0, floor=0.3)
    sent, out = _run(governed(_squeeze(80), gov, "grasp"), _ramp(1350, 20, 60) + [[REF] * 3] * 5)
    assert out.success, out.reason
    assert len(sent) > 3  # sent again as the scale moved
    last = sent[-1]
    assert last.max_torque[0] == pytest.approx(last.max_torque[2])
    assert last.max_torque[2] < 0.5 * 1.5  # lowered well below the grasp's 1.5
    assert last.max_torque[2] >= 0.3 * 1.5 - 1e-9  # not below the floor
    assert last.max_torque[3] == pytest.approx(1.0)  # the spread's untouched
    assert np.asarray(last.value) == pytest.approx([2.0, 2.0, 2.0, 0.3])  # same goals
    assert out.metrics["torque_scale_min"] < 0.5


def test_it_comes_back_when_the_strain_falls():
    gov = StrainGovernor(soft=1200, limit=1500, rate=25.0)
    strains = _ramp(1300, 5, 20) + [[REF, REF, REF - 900]] * 200
    _run(governed(_squeeze(len(strains) - 2), gov, "grasp"), strains)
    assert gov.min_scale < 0.5 and gov.scale == pytest.approx(1.0)


def test_a_stalled_finger_resent_keeps_its_place_from_then_on():
    """The hand reports F1 STALLED when the first re-send goes out; the hold it gets
    makes it REACHED; later re-sends must keep that hold, not its old goal 2.0 (which
    would start the stalled finger's move again)."""
    gov = StrainGovernor(soft=1200, limit=1500)
    stalled = (FingerStatus.STALLED, FingerStatus.MOVING, FingerStatus.MOVING, FingerStatus.REACHED)
    reached = (FingerStatus.REACHED, FingerStatus.MOVING, FingerStatus.MOVING, FingerStatus.REACHED)
    sent, _ = _run(governed(_squeeze(80), gov, "grasp"), _ramp(1350, 10, 60) + [[REF] * 3] * 5,
                   lambda k: stalled if k < 25 else reached)
    resent = sent[1:]
    assert len(resent) >= 3
    for again in resent:
        assert again.value[0] == pytest.approx(1.2)  # where the stalled motor was
        assert again.value[1] == pytest.approx(2.0)  # a moving finger keeps its goal


def test_the_rate_is_per_second_and_counts_new_readings_only():
    """The real hand's gauges are read every 12th cycle: the same reading repeated
    is not a new one, and the fall over a time is the same however often it comes."""
    ref = [[REF + k % 2] * 3 for k in range(10)]
    fast = StrainGovernor(soft=1200, limit=1500, rate=5.0)
    _run(governed(_squeeze(104), fast, "grasp"), ref + [[REF, REF, REF - 1300 - k % 2] for k in range(96)],
         jitter=False)
    slow = StrainGovernor(soft=1200, limit=1500, rate=5.0)
    _run(governed(_squeeze(104), slow, "grasp"), ref + [[REF, REF, REF - 1300 - (k // 12) % 2] for k in range(96)],
         jitter=False)
    # 96 ticks above soft, 0.19 s: exp(-5 * 0.19) = 0.39 either way (read every tick or every 12th)
    assert fast.scale == pytest.approx(np.exp(-5 * 0.19), abs=0.02)
    assert slow.scale == pytest.approx(np.exp(-5 * 0.168), abs=0.02)  # the last reading at tick 84
    once = StrainGovernor(soft=1200, limit=1500, rate=15.0)
    _run(governed(_squeeze(68), once, "grasp"), ref + [[REF, REF, REF - 1300]] * 60, jitter=False)
    assert once.scale == pytest.approx(np.exp(-15 * 0.002))  # one new reading above soft, not 60


def test_the_limit_stops_the_primitive_and_holds_the_fingers():
    gov = StrainGovernor(soft=0, limit=1500)  # governor off: the limit alone
    sent, out = _run(governed(_squeeze(200), gov, "lift"), _ramp(1600, 10, 100))
    assert not out.success and out.stage == "lift" and "strain above limit" in out.reason
    assert out.metrics["max_strain_delta"][2] > 1500
    hold = sent[-1]
    want = HandCommand.hold(_state([REF] * 3).robot.hand)
    assert hold.mode == want.mode and np.asarray(hold.value) == pytest.approx(np.asarray(want.value))


def test_a_saturated_gauge_is_a_sensor_fault_not_a_strain():
    gov = StrainGovernor(soft=1200, limit=1500)
    strains = [[REF] * 3] * 20 + [[REF, 4095, REF]] * 5
    _, out = _run(governed(_squeeze(100), gov, "transport"), strains)
    assert not out.success and out.stage == "transport" and "saturated" in out.reason
    assert max(out.metrics["max_strain_delta"]) < 50  # the saturated reading is not counted


def test_a_primitive_that_ends_at_once_passes_its_outcome_through():
    def at_once():
        return Outcome(False, "lift", "nothing to lift", {})
        yield  # a generator

    gen = governed(at_once(), StrainGovernor(soft=1200, limit=1500), "lift")
    with pytest.raises(StopIteration) as stop:
        next(gen)
    assert stop.value.value.reason == "nothing to lift"
