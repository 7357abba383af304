"""`grasp-hal compare`: two reports of the same trials are the same; one digit apart is not."""

from __future__ import annotations

import copy
import json

from grasp_hal.cli import main
from grasp_hal.evaluation.compare import differences

REPORT = {"config": {"commit": "abc"}, "trials": [
    {"name": "pen", "index": 0, "baseline": False, "success": True, "placement_error_m": 0.0123456789,
     "wall_s": 3.2, "goal_id": "x1", "robot": "wam0"},
    {"name": "pen", "index": 1, "baseline": False, "success": False, "placement_error_m": 0.2,
     "wall_s": 3.0, "goal_id": "x2", "robot": "wam1"}]}


def test_the_same_trials_run_elsewhere_are_the_same(tmp_path, capsys):
    other = copy.deepcopy(REPORT)
    for t in other["trials"]:
        t.update(wall_s=9.9, goal_id="other", robot="in-process")  # how, not what
    assert differences(REPORT, other) == []
    (tmp_path / "a.json").write_text(json.dumps(REPORT))
    (tmp_path / "b.json").write_text(json.dumps(other))
    assert main(["compare", str(tmp_path / "a.json"), str(tmp_path / "b.json")]) == 0
    assert "the same 2 trials" in capsys.readouterr().out


def test_a_last_digit_or_a_missing_trial_is_a_difference(tmp_path, capsys):
    other = copy.deepcopy(REPORT)
    other["trials"][0]["placement_error_m"] = 0.0123456788
    del other["trials"][1]
    diff = differences(REPORT, other)
    assert diff == ["pen trial 1: only in the first report",
                    "pen trial 0: placement_error_m 0.0123456789 != 0.0123456788"]
    (tmp_path / "a.json").write_text(json.dumps(REPORT))
    (tmp_path / "b.json").write_text(json.dumps(other))
    assert main(["compare", str(tmp_path / "a.json"), str(tmp_path / "b.json")]) == 1
    (tmp_path / "c.json").write_text("not json")
    assert main(["compare", str(tmp_path / "a.json"), str(tmp_path / "c.json")]) == 2
