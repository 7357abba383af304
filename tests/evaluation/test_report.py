"""Statistics and the Table 1 report, on hand-made results."""

import json

import pytest

from grasp_hal.evaluation.report import build_report, markdown
from grasp_hal.evaluation.runner import plan
from grasp_hal.evaluation.stats import wilson_ci
from grasp_hal.evaluation.trials import TrialResult, trial_seed


def test_wilson_interval_known_values():
    lo, hi = wilson_ci(22, 24)  # the paper's Maglite: 92 %
    assert lo == pytest.approx(0.742, abs=0.002) and hi == pytest.approx(0.977, abs=0.002)
    assert wilson_ci(0, 10)[0] == 0.0 and wilson_ci(10, 10)[1] == 1.0
    assert wilson_ci(10, 10)[0] == pytest.approx(0.722, abs=0.002)


def test_seeds_do_not_depend_on_order_or_workers():
    a = plan([("pen", "pen"), ("hammer", "hammer")], 3, 7, {}, baseline=True)
    b = plan([("hammer", "hammer"), ("pen", "pen")], 3, 7, {}, baseline=True)
    key = lambda s: (s.name, s.index, s.baseline)  # noqa: E731
    assert sorted((key(s), s.seed) for s in a) == sorted((key(s), s.seed) for s in b)
    assert trial_seed(7, "pen", 0) != trial_seed(7, "pen", 1) != trial_seed(8, "pen", 1)
    # the baseline runs on the very same seeds
    ours = {(s.name, s.index): s.seed for s in a if not s.baseline}
    base = {(s.name, s.index): s.seed for s in a if s.baseline}
    assert ours == base


def _r(name, i, ok, stage="done", baseline=False, strain=(10, 20, 30), attempts=1):
    return TrialResult(name=name, index=i, seed=i, baseline=baseline, success=ok, stage=stage,
                       reason="", claimed_success=ok, robot="wam0", max_strain=list(strain), attempts=attempts,
                       max_wrist_force_n=3.0, lift_height_m=0.12 if ok else None,
                       placement_error_m=0.01 if ok else None, impact_speed_mps=0.03 if ok else None)


def test_report_has_every_field_and_counts_failures_by_stage():
    res = [_r("pen", 0, True), _r("pen", 1, False, "grasp", strain=(5, 500, 1)), _r("pen", 2, False, "lift"),
           _r("pen", 0, False, "lift", baseline=True), _r("pen", 1, True, baseline=True)]
    rep = build_report(res, {"seed": 0})
    o = rep["objects"][0]
    for k in ("name", "trials", "successes", "success_rate", "ci95", "failures_by_stage", "max_strain", "baseline"):
        assert k in o
    assert o["trials"] == 3 and o["successes"] == 1
    assert o["failures_by_stage"] == {"grasp": 1, "lift": 1}
    assert o["max_strain"] == [10, 500, 30]
    assert o["baseline"]["trials"] == 2 and o["baseline"]["successes"] == 1
    assert o["strain_limit_breaches"] == 0
    over = build_report([_r("pen", 0, False, "grasp", strain=(5, 1500, 1))], {})["objects"][0]
    assert over["strain_limit_breaches"] == 1  # at the grasp's limit counts as a breach
    assert o["governed_trials"] == 0
    gov = _r("pen", 3, True)
    gov.torque_scale_min = 0.7  # the strain governor lowered the finger torques in this one
    assert build_report([gov, _r("pen", 4, True)], {})["objects"][0]["governed_trials"] == 1
    json.dumps(rep)  # serialisable
    md = markdown(rep)
    assert "| pen | 3 | 33 % |" in md and "baseline" in md


def test_a_success_after_a_retry_is_not_a_first_attempt_success():
    res = [_r("hammer", 0, True), _r("hammer", 1, True, attempts=2), _r("hammer", 2, False, "lift", attempts=2)]
    o = build_report(res, {})["objects"][0]
    assert o["successes"] == 2 and o["first_attempt_successes"] == 1
    assert o["first_attempt_rate"] == pytest.approx(1 / 3)
    assert "| hammer | 3 | 67 % | 21-94 % | 33 % |" in markdown(build_report(res, {}))


def test_claims_the_lift_could_not_check_are_counted_and_said():
    light = [_r("pen", i, i < 2) for i in range(3)]
    for r in light:
        r.hold_checked_by = "nothing"  # 0.1 N: under what the wrist weighs
    heavy = _r("hammer", 0, True)
    heavy.hold_checked_by = "wrist"
    rep = build_report(light + [heavy], {})
    by = {o["name"]: o for o in rep["objects"]}
    assert by["pen"]["unchecked_claims"] == 2 and by["hammer"]["unchecked_claims"] == 0
    assert "claimed with no check of the hold (too light for the wrist to weigh): pen 2 of 3" in markdown(rep)


def test_eval_surface_error_options_reach_the_perception_error():
    from grasp_hal.cli import parser
    from grasp_hal.evaluation.cli import parse_error
    from grasp_hal.sim_driver.perception_model import PerceptionError

    args = parser().parse_args(["eval", "--surface-error", "0.004", "--surface-tilt-error", "8"])
    err = parse_error(args)
    assert err["surface_height_m"] == [0.0, 0.004] and err["surface_tilt_deg"] == [0.0, 8.0]
    assert err["position_m"] == [0.01, 0.02]  # the paper's, kept
    assert PerceptionError.from_dict(err).surface_tilt_deg == (0.0, 8.0)  # what sim/reset accepts
    with pytest.raises(SystemExit, match="surface_tilt_deg"):  # refused before any robot starts
        parse_error(parser().parse_args(["eval", "--surface-tilt-error", "25"]))
