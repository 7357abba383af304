"""The geometric baseline watches no gauge, but its fingers' strain is measured all
the same (`sensing.strain_spanned`), so its column's max strain and strain-limit
breaches in an evaluation compare with ours."""

from types import SimpleNamespace

import numpy as np
import pytest

from grasp_hal.control.engine import Action, Engine, Outcome
from grasp_hal.control.primitives.sensing import strain_spanned
from grasp_hal.evaluation.trials import trial_seed
from grasp_hal.services.loopback import Loopback
from grasp_hal.sim_driver.driver import SimDriver

#: the trials these tests pin were drawn with the simulator's exact object model
EXACT = {"model": "exact"}


def _state(raw):
    return SimpleNamespace(robot=SimpleNamespace(strain=SimpleNamespace(raw=tuple(raw))))


def test_the_span_is_from_the_first_states_and_the_body_sees_every_state():
    seen = []

    def body():
        while len(seen) < 15:
            seen.append((yield Action()))
        return Outcome(True, "done", "", {"max_strain_delta": [5.0, 0.0, 0.0], "other": 1})

    states = [_state((2000 + (i % 2), 2100, 1900)) for i in range(10)]  # mean 2000.5, 2100, 1900
    states += [_state((2003, 2350, 1700)), _state((2000, 2100, 1900))] + [_state((2000, 2100, 1900))] * 3
    gen = strain_spanned(body())
    next(gen)
    with pytest.raises(StopIteration) as stop:
        for s in states:
            gen.send(s)
    out = stop.value.value
    assert seen == states  # the body got every state, in order
    assert out.success and out.stage == "done" and out.metrics["other"] == 1
    # F1: the body's own 5 counts beat the 2.5 seen; F2 +250; F3 -200 (a change either way)
    assert out.metrics["max_strain_delta"] == pytest.approx([5.0, 250.0, 200.0])


def test_the_baselines_closure_shows_in_its_strain():
    lb = Loopback(SimDriver(object="hammer"), Engine())
    lb.reset(object="hammer", seed=trial_seed(0, "hammer", 0), perception_error=EXACT)
    r = lb.run("baseline_pick_and_place", max_s=60.0)
    assert r["stage"] not in ("approach",), r["reason"]  # it reached the object and closed
    # closing by position with 1.5 N m on a hammer strains the fingers it closes on
    assert np.max(r["metrics"]["max_strain_delta"]) > 100, r["metrics"]["max_strain_delta"]
