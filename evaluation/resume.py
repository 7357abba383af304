"""`grasp-hal eval --resume REPORT`: continue an evaluation from its report.

An interrupted run (Ctrl-C) writes the trials it finished; a run of 50 trials
can be extended to 100. The trials already in the report are kept as they are
and only the missing ones run, which gives the same report as one run would,
because a trial depends only on (seed, object, index, baseline) and the code.
So the report must have been made with the same seed, perception error and
parameters, and every kept trial's seed must be the one the plan gives it;
anything else is refused with the field that differs. `--baseline` may differ:
a report made without it gets the baseline column beside its trials (only the
baseline's trials run), and a baseline's trials that this run does not plan are
left out. The commits of both runs
are recorded (`evaluation.report.commit`): trials made by other code are named, not silently mixed in.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

from grasp_hal.evaluation.trials import TrialResult, TrialSpec

#: config fields that must match for the kept trials to belong to this run
MUST_MATCH = ("seed", "perception_error", "params", "command_latency", "latency_jitter", "controller_rate",
              "driver")
#: what a report made before a field existed ran with (no latency was modelled then, the
#: controller ran at the driver's 500 Hz, the sim drove)
BEFORE = {"command_latency": 0.0, "latency_jitter": 0.0, "controller_rate": 500.0, "driver": "sim"}


class ResumeError(ValueError):
    pass


def load(path: str | Path) -> dict[str, Any]:
    try:
        report = json.loads(Path(path).read_text())
    except OSError as exc:
        raise ResumeError(f"--resume: cannot read {path}: {exc.strerror}") from None
    except json.JSONDecodeError as exc:
        raise ResumeError(f"--resume: {path} is not JSON ({exc})") from None
    if not isinstance(report, dict) or not isinstance(report.get("config"), dict) \
            or not isinstance(report.get("trials"), list):
        raise ResumeError(f"--resume: {path} is not a `grasp-hal eval --json` report (no config and trials)")
    return report


def kept_trials(report: dict[str, Any], config: dict[str, Any], specs: list[TrialSpec],
                path: str | Path = "report") -> list[TrialResult]:
    """The report's trials that belong to the planned run `specs` with `config`."""
    old = report["config"]
    for key in MUST_MATCH:
        if old.get(key, BEFORE.get(key)) != config.get(key, BEFORE.get(key)):
            raise ResumeError(f"--resume: {path} was made with {key} = {json.dumps(old.get(key))}, "
                              f"this run has {json.dumps(config.get(key))}; they must match")
    if old.get("sweep") or config.get("sweep"):
        raise ResumeError("--resume: not with --sweep")
    planned = {(s.name, s.index, s.baseline): s.seed for s in specs}
    names = {f.name for f in dataclasses.fields(TrialResult)}
    kept: list[TrialResult] = []
    for i, t in enumerate(report["trials"]):
        try:
            r = TrialResult(**{k: v for k, v in t.items() if k in names})
        except TypeError as exc:
            raise ResumeError(f"--resume: {path}: trials[{i}]: {exc}") from None
        key = (r.name, r.index, r.baseline)
        if key not in planned:
            continue  # another object, or beyond --trials: not part of this run
        if planned[key] != r.seed:
            raise ResumeError(f"--resume: {path}: trials[{i}] ({r.name} #{r.index}) has seed {r.seed}, "
                              f"the plan gives {planned[key]}")
        kept.append(r)
    return kept
