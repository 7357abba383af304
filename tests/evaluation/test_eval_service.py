"""`grasp-hal eval` through real service stacks: the JSON has every field, the
baseline runs on the same seeds, plots are written, and two workers give the
same results as one."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
FIELDS = ("name", "trials", "successes", "success_rate", "ci95", "failures_by_stage", "max_strain")


def _eval(tmp: Path, *args: str) -> dict:
    out = tmp / "report.json"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run(
        [sys.executable, "-m", "grasp_hal", "eval", "--json", str(out), *args],
        capture_output=True, text=True, cwd=ROOT, env=env, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "| pipe |" in proc.stdout  # the Markdown table on the terminal
    return json.loads(out.read_text())


def _key(trial: dict) -> tuple:
    return (trial["name"], trial["index"], trial["baseline"], trial["seed"], trial["success"], trial["stage"],
            round(trial["sim_s"], 3), [round(x) for x in trial["max_strain"]])


@pytest.fixture(scope="module")
def one_worker(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, Path]:
    tmp = tmp_path_factory.mktemp("eval1")
    return _eval(tmp, "--object", "pipe", "--trials", "2", "--seed", "5", "--baseline",
                 "--plots", str(tmp / "plots")), tmp / "plots"


def test_report_has_every_field_and_the_baseline(one_worker):
    report, _ = one_worker
    (obj,) = report["objects"]
    for k in FIELDS:
        assert k in obj and k in obj["baseline"], k
    assert obj["trials"] == 2 and obj["baseline"]["trials"] == 2
    ours = {t["index"]: t["seed"] for t in report["trials"] if not t["baseline"]}
    base = {t["index"]: t["seed"] for t in report["trials"] if t["baseline"]}
    assert ours == base  # same seeds, so the columns compare trial by trial
    for t in report["trials"]:
        for k in ("stage", "reason", "max_strain", "max_wrist_force_n", "lift_height_m",
                  "placement_error_m", "impact_speed_mps"):
            assert k in t
        if not t["baseline"]:  # how each attempt ended, the last one the trial's own
            assert t["attempt_stages"] and len(t["attempt_stages"]) == t["attempts"]
            assert (t["attempt_stages"][-1] == "done") == t["claimed_success"]
        assert 0.01 <= t["perception_error_m"] <= 0.02 + 1e-9
        assert 5 - 1e-6 <= t["perception_error_deg"] <= 10 + 1e-6


def test_release_is_gentle(one_worker):
    """The compliant release puts the object down below 0.1 m/s."""
    report, _ = one_worker
    placed = [t for t in report["trials"] if t["success"] and not t["baseline"]]
    assert placed, "no trial succeeded: nothing to measure"
    for t in placed:
        assert t["impact_speed_mps"] is not None and t["impact_speed_mps"] < 0.1, t


def test_plots_are_written(one_worker):
    _, plots = one_worker
    for name in ("success.png", "landing.png", "grasping.png"):
        f = plots / name
        assert f.is_file() and f.stat().st_size > 5000, name


def test_two_workers_give_the_same_results_as_one(one_worker, tmp_path):
    report, _ = one_worker
    two = _eval(tmp_path, "--object", "pipe", "--trials", "2", "--seed", "5", "--baseline", "--workers", "2")
    assert sorted(two["config"]["robots"]) == ["wam0", "wam1"]
    assert {t["robot"] for t in two["trials"]} == {"wam0", "wam1"}  # the work was shared
    assert sorted(map(_key, two["trials"])) == sorted(map(_key, report["trials"]))


def test_the_in_process_evaluation_gives_the_services_trials(one_worker, tmp_path):
    """`--in-process` (worker processes on the loopback, no transport) scores the same
    trials as the service, to the last digit of what the report keeps."""
    report, _ = one_worker
    local = _eval(tmp_path, "--object", "pipe", "--trials", "2", "--seed", "5", "--baseline", "--workers", "2",
                  "--in-process")
    assert local["config"]["in_process"] is True
    assert sorted(map(_key, local["trials"])) == sorted(map(_key, report["trials"]))
    for a, b in zip(sorted(local["trials"], key=_key), sorted(report["trials"], key=_key), strict=True):
        assert a["placement_error_m"] == b["placement_error_m"] and a["max_strain"] == b["max_strain"]


def _interrupted_eval(tmp_path: Path, args: list[str], first: bytes, pauses: list[float],
                      wait_s: float) -> tuple[subprocess.Popen, str, dict]:
    """Start `grasp-hal eval --json OUT ARGS`, wait for the progress bar to show
    `first`, then send one SIGINT after each pause [s]; returns the finished
    process, its stderr and the report."""
    import signal
    import time

    out = tmp_path / "report.json"
    log = tmp_path / "stderr.txt"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    with log.open("wb") as err:
        proc = subprocess.Popen([sys.executable, "-m", "grasp_hal", "eval", "--json", str(out), *args],
                                stdout=subprocess.DEVNULL, stderr=err, cwd=ROOT, env=env)
        deadline = time.monotonic() + 300
        while first not in log.read_bytes() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.2)  # the progress bar
        assert first in log.read_bytes(), log.read_text(errors="replace")[-2000:]
        for pause in pauses:
            time.sleep(pause)
            proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=wait_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            raise
    text = log.read_text(errors="replace")
    assert proc.returncode == 1, text[-3000:]  # the report is written, but the run is not finished
    return proc, text, json.loads(out.read_text())


def test_ctrl_c_keeps_the_trials_done(tmp_path):
    """Interrupting a long run loses nothing finished: the trials in flight end,
    no more start, the report (marked interrupted) is written, every process exits."""
    _, text, report = _interrupted_eval(
        tmp_path, ["--object", "pipe", "--trials", "6", "--seed", "5", "--baseline"], b"1/12 trials",
        [0.0], wait_s=120)
    assert report["config"].get("interrupted") is True
    done = len(report["trials"])
    assert 1 <= done < 12, done
    assert "interrupted" in text


def test_a_second_ctrl_c_cancels_the_trials_in_flight_and_exits_cleanly(tmp_path):
    """Ctrl-C twice: the goals in flight are cancelled (not left running inside a
    query when the interpreter exits, which aborted it: "FATAL: exception not
    rethrown"), the cancelled trials are not kept, the report is written."""
    # the second trial's pick-and-place under way at the first Ctrl-C
    _, text, report = _interrupted_eval(
        tmp_path, ["--object", "pipe", "--trials", "6", "--seed", "5"], b"1/6 trials", [2.0, 1.0], wait_s=60)
    assert "abandoning" in text and "FATAL" not in text, text[-3000:]
    assert report["config"].get("interrupted") is True
    assert all("cancel" not in str(t["reason"]) for t in report["trials"])
    assert 1 <= len(report["trials"]) < 6


def test_resume_runs_only_the_missing_trials(one_worker, tmp_path):
    """`--resume`: an earlier report's trials are kept as they are, only the
    missing ones run, and a report made with other settings is refused."""
    report, _ = one_worker
    first = tmp_path / "first.json"
    first.write_text(json.dumps(report))
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    bad = subprocess.run(
        [sys.executable, "-m", "grasp_hal", "eval", "--object", "pipe", "--trials", "3", "--seed", "6",
         "--baseline", "--resume", str(first)], capture_output=True, text=True, cwd=ROOT, env=env, timeout=120)
    assert bad.returncode == 2 and "seed = 5" in bad.stderr and "must match" in bad.stderr, bad.stderr[-2000:]
    more = _eval(tmp_path, "--object", "pipe", "--trials", "3", "--seed", "5", "--baseline", "--resume", str(first))
    assert more["config"]["resumed_from"]["trials"] == 4
    old = {(t["name"], t["index"], t["baseline"]): t for t in report["trials"]}
    got = [(t["index"], t["baseline"]) for t in more["trials"]]
    assert got == [(0, False), (0, True), (1, False), (1, True), (2, False), (2, True)]
    for t in more["trials"]:
        if t["index"] < 2:  # kept, not run again: even the wall time and goal id are the old ones
            assert t == old[(t["name"], t["index"], t["baseline"])]
    (obj,) = more["objects"]
    assert obj["trials"] == 3 and obj["baseline"]["trials"] == 3


def test_params_reach_every_trial_and_bad_ones_are_refused_first(one_worker, tmp_path):
    """`--params`: pick_and_place's parameters for every trial (an ablation on the
    same seeds), recorded in the config; checked before any robot starts (the
    field named, exit 2); a report made with other params is not resumed."""
    report, _ = one_worker
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    bad = subprocess.run(
        [sys.executable, "-m", "grasp_hal", "eval", "--object", "pipe", "--trials", "1",
         "--params", '{"lift": {"height": 3}}'], capture_output=True, text=True, cwd=ROOT, env=env, timeout=60)
    assert bad.returncode == 2 and "params.lift.height" in bad.stderr, bad.stderr[-2000:]
    first = tmp_path / "first.json"
    first.write_text(json.dumps(report))
    mixed = subprocess.run(
        [sys.executable, "-m", "grasp_hal", "eval", "--object", "pipe", "--trials", "2", "--seed", "5",
         "--baseline", "--params", '{"lift_height": 0.05}', "--resume", str(first)],
        capture_output=True, text=True, cwd=ROOT, env=env, timeout=60)
    assert mixed.returncode == 2 and "params" in mixed.stderr and "must match" in mixed.stderr, mixed.stderr[-2000:]
    got = _eval(tmp_path, "--object", "pipe", "--trials", "1", "--seed", "5", "--params", '{"lift_height": 0.05}')
    assert got["config"]["params"] == {"lift_height": 0.05}
    (t,) = got["trials"]
    assert t["lift_height_m"] is not None and abs(t["lift_height_m"] - 0.05) < 0.01, t  # default 0.12
