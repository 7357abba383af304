"""A full pick_and_place through the service on the hammer, the pen and
the Maglite, with the paper's perception error (1-2 cm, 5-10 deg), seeded,
succeeds: claimed by the controller *and* confirmed from the simulator's truth
(the object lies within 5 cm of where it was carried, back on the table).

Each runs as `grasp-hal eval --trials 1 --seed 0`: its own stack of processes
(supervisor, sim driver, controller), the trial's reset and the remote
pick_and_place query, scored by evaluation/trials.py."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _one_trial(tmp: Path, name: str) -> dict:
    out = tmp / f"{name}.json"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run(
        [sys.executable, "-m", "grasp_hal", "eval", "--object", name, "--trials", "1", "--seed", "0",
         "--json", str(out)],
        capture_output=True, text=True, cwd=ROOT, env=env, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads(out.read_text())
    (trial,) = report["trials"]
    return trial


@pytest.mark.parametrize("name", [
    "hammer",
    "maglite",
    "pen",
])
def test_pick_and_place_succeeds(name: str, tmp_path: Path) -> None:
    t = _one_trial(tmp_path, name)
    assert 0.01 <= t["perception_error_m"] <= 0.02 + 1e-9
    assert 5 - 1e-6 <= t["perception_error_deg"] <= 10 + 1e-6
    assert t["success"], f"{name}: stage {t['stage']}: {t['reason']} (moved {t['object_displacement_m']})"
    assert t["impact_speed_mps"] is not None and t["impact_speed_mps"] < 0.1
    assert max(t["max_strain"]) < 1500  # the grasp's strain limit, counts from the landed reference
