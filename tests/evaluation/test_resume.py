"""`grasp-hal eval --resume`: which of a report's trials belong to the run (no service)."""

import dataclasses

import pytest

from grasp_hal.evaluation import resume
from grasp_hal.evaluation.runner import plan
from grasp_hal.evaluation.trials import TrialResult

ERR = {"position_m": [0.01, 0.02], "orientation_deg": [5, 10]}


def _report(baseline: bool, seed: int = 0) -> dict:
    specs = plan([("pipe", "pipe")], 2, seed, ERR, baseline)
    trials = [dataclasses.asdict(TrialResult(s.name, s.index, s.seed, s.baseline, True, "done", "", True, "wam0"))
              for s in specs]
    return {"config": {"seed": seed, "perception_error": ERR, "baseline": baseline, "params": {}}, "trials": trials}


def test_a_report_without_the_baseline_gets_its_column():
    """--baseline on a report made without it keeps the primitive's trials: only
    the baseline's run."""
    specs = plan([("pipe", "pipe")], 2, 0, ERR, True)
    config = {"seed": 0, "perception_error": ERR, "baseline": True, "params": {}}
    kept = resume.kept_trials(_report(False), config, specs)
    assert [(r.index, r.baseline) for r in kept] == [(0, False), (1, False)]
    # and the other way: a baseline's trials this run does not plan are left out
    config = dict(config, baseline=False)
    kept = resume.kept_trials(_report(True), config, plan([("pipe", "pipe")], 2, 0, ERR, False))
    assert [(r.index, r.baseline) for r in kept] == [(0, False), (1, False)]


@pytest.mark.parametrize("field, value", [("seed", 1), ("perception_error", {"position_m": [0, 0.03]}),
                                          ("params", {"lift_height": 0.05})])
def test_other_settings_are_refused_by_name(field, value):
    config = dict({"seed": 0, "perception_error": ERR, "baseline": False, "params": {}}, **{field: value})
    with pytest.raises(resume.ResumeError, match=f"{field} = .*must match"):
        resume.kept_trials(_report(False), config, plan([("pipe", "pipe")], 2, 0, ERR, False))
