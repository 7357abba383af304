"""The stricter, truthful scoring: lifted clear of the table, put down within 5 cm of
the place target actually commanded, at rest on the table; the earlier final-pose
rule's verdict kept beside it and the flips counted; the perceived-model options."""

from __future__ import annotations

import numpy as np
import pytest

from grasp_hal.evaluation.report import build_report, markdown
from grasp_hal.evaluation.trials import TrialSpec, run_trial

START = [0.55, 0.0, -0.34]


class FakeClient:
    """What run_trial asks of a client: a reset, a claimed success, the end truth."""

    def __init__(self, end_xy, truth, claimed=True):
        self.end = [end_xy[0], end_xy[1], START[2]]
        self.truth = truth
        self.claimed = claimed

    def reset(self, **_):
        return {"true": {"pos": START, "quat": [1, 0, 0, 0]},
                "perceived": {"pos": START, "quat": [1, 0, 0, 0]}}

    def run(self, primitive, params, timeout=0.0):
        return {"success": self.claimed, "stage": "done", "metrics": {}}

    def object_pose(self):
        return {"pos": self.end, "quat": [1, 0, 0, 0], "truth": self.truth}


def _truth(clear=0.10, end_clear=0.0, speed=0.0, offset=(0.0, 0.0)):
    return {"max_clearance_m": clear, "liftoff_offset": list(offset), "clearance_m": end_clear,
            "speed_mps": speed, "spin_radps": 0.0, "looks": 0}


def _spec(params=None):
    return TrialSpec("pipe", "pipe", 0, 1, {}, params=params)


def test_a_carried_object_put_down_at_the_target_at_rest_succeeds():
    r = run_trial(FakeClient((0.55, 0.12), _truth()), _spec(), "wam0")
    assert r.success and r.stage == "done" and r.success_final_pose


def test_an_object_dragged_to_the_target_is_not_a_success():
    r = run_trial(FakeClient((0.55, 0.12), _truth(clear=0.02)), _spec(), "wam0")
    assert not r.success and r.stage == "not_lifted" and "0.020 m of 0.03 m" in r.reason
    assert r.success_final_pose  # what the final-pose rule called it


def test_an_object_still_rolling_or_off_the_table_is_not_put_down():
    rolling = run_trial(FakeClient((0.55, 0.12), _truth(speed=0.05)), _spec(), "wam0")
    assert not rolling.success and rolling.stage == "not_at_rest"
    on_finger = run_trial(FakeClient((0.55, 0.12), _truth(end_clear=0.02)), _spec(), "wam0")
    assert not on_finger.success and on_finger.stage == "not_at_rest"


def test_the_place_target_is_the_commanded_offset_not_the_default():
    params = {"offset": [0.0, -0.10, 0.0]}
    at_default = run_trial(FakeClient((0.55, 0.12), _truth()), _spec(params), "wam0")
    assert not at_default.success and at_default.stage == "placement"
    np.testing.assert_allclose(at_default.place_target, [0.55, -0.10])
    at_commanded = run_trial(FakeClient((0.55, -0.10), _truth()), _spec(params), "wam0")
    assert at_commanded.success and not at_commanded.success_final_pose
    # a destination for the palm: the object where it hung from the palm when lifted
    dest = {"destination": [0.45, 0.20, 0.0]}
    r = run_trial(FakeClient((0.47, 0.19), _truth(offset=(0.02, -0.01))), _spec(dest), "wam0")
    np.testing.assert_allclose(r.place_target, [0.47, 0.19])
    assert r.success


def test_the_report_counts_the_successes_the_stricter_rule_flips():
    res = [run_trial(FakeClient((0.55, 0.12), _truth(clear=c)), _spec(), "wam0") for c in (0.1, 0.01, 0.02)]
    for i, r in enumerate(res):
        r.index = i
    o = build_report(res, {})["objects"][0]
    assert o["successes"] == 1 and o["final_pose_successes"] == 3
    assert o["flipped_to_failure"] == 2 and o["flipped_to_success"] == 0
    assert "the stricter rule fails: pipe 2" in markdown(build_report(res, {}))


def test_eval_perceive_options_reach_the_perception_error_and_the_config():
    from grasp_hal.cli import parser
    from grasp_hal.evaluation.cli import parse_error
    from grasp_hal.sim_driver.perception_model import PerceptionError

    err = parse_error(parser().parse_args(["eval"]))
    assert err["shape_m"] == 0.002 and err["surface_height_m"] == [0.0, 0.005]
    assert err["mass_known"] is True and err["model"] == "parts"
    err = parse_error(parser().parse_args(["eval", "--perceive", "box", "--shape-error", "0.004", "--mass-unknown"]))
    assert (err["model"], err["shape_m"], err["mass_known"]) == ("box", 0.004, False)
    exact = parse_error(parser().parse_args(["eval", "--perceive", "exact"]))
    assert PerceptionError.from_dict(exact) == PerceptionError.from_dict({"model": "exact"})
    assert exact["surface_height_m"] == [0.0, 0.0] and exact["mass_known"] is True
    with pytest.raises(SystemExit, match="shape_m"):
        parse_error(parser().parse_args(["eval", "--perceive", "exact", "--shape-error", "0.002"]))
    with pytest.raises(SystemExit, match="shape_m"):
        parse_error(parser().parse_args(["eval", "--shape-error", "0.5"]))
