"""Aggregate trial results into the Table 1 view: per object, success rate with
its 95 % interval and failures by stage, beside the baseline."""

from __future__ import annotations

import subprocess
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from grasp_hal.evaluation.stats import wilson_ci
from grasp_hal.evaluation.trials import TrialResult
from grasp_hal.hal.strain import STRAIN_LIMIT


def commit() -> str:
    """The checkout's commit (with `+dirty` for uncommitted changes), or "unknown"."""
    root = Path(__file__).resolve().parents[1]
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True,
                              text=True, timeout=5, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                               capture_output=True, text=True, timeout=5, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return head + ("+dirty" if dirty else "")


def summarize(results: list[TrialResult]) -> dict[str, Any]:
    ok = [r for r in results if r.success]
    n = len(results)
    lo, hi = wilson_ci(len(ok), n)
    strains = np.array([r.max_strain for r in results]) if results else np.zeros((0, 3))

    def _max(vals: list[float | None]) -> float | None:
        v = [x for x in vals if x is not None]
        return float(max(v)) if v else None

    def _mean(vals: list[float | None]) -> float | None:
        v = [x for x in vals if x is not None]
        return float(np.mean(v)) if v else None

    first = sum(1 for r in ok if r.attempts == 1)
    return {
        "trials": n,
        "successes": len(ok),
        "success_rate": len(ok) / n if n else 0.0,
        "ci95": [lo, hi],
        "first_attempt_successes": first,  # without the retry (the paper's Table 1 counts one attempt)
        "first_attempt_rate": first / n if n else 0.0,
        "failures_by_stage": dict(Counter(r.stage for r in results if not r.success)),
        "max_strain": strains.max(axis=0).tolist() if n else [0.0, 0.0, 0.0],
        "max_wrist_force_n": _max([r.max_wrist_force_n for r in results]),
        "mean_lift_height_m": _mean([r.lift_height_m for r in ok]),
        "mean_placement_error_m": _mean([r.placement_error_m for r in ok]),
        "max_impact_speed_mps": _max([r.impact_speed_mps for r in ok]),
        "mean_sim_s": _mean([r.sim_s for r in results]),
        "mean_wall_s": _mean([r.wall_s for r in results]),
        "strain_limit_breaches": int(sum(1 for r in results if max(r.max_strain, default=0.0) >= STRAIN_LIMIT)),
        # trials where the strain governor lowered the finger torques (StrainGovernor)
        "governed_trials": int(sum(1 for r in results if r.torque_scale_min < 1.0)),
        # claimed successes whose hold nothing checked (an object under the wrist's 0.5 N)
        "unchecked_claims": int(sum(1 for r in results if r.claimed_success and r.hold_checked_by == "nothing")),
        # the final-pose rule's verdict against this one's: successes it gave that this
        # rule does not (a drag, a target that ignored --params, not at rest), and back
        "final_pose_successes": int(sum(1 for r in results if r.success_final_pose)),
        "flipped_to_failure": int(sum(1 for r in results if r.success_final_pose and not r.success)),
        "flipped_to_success": int(sum(1 for r in results if r.success and not r.success_final_pose)),
    }


def build_report(results: list[TrialResult], config: dict[str, Any]) -> dict[str, Any]:
    names = list(dict.fromkeys(r.name for r in results))
    objects = []
    for name in names:
        mine = [r for r in results if r.name == name and not r.baseline]
        base = [r for r in results if r.name == name and r.baseline]
        entry = {"name": name, **summarize(mine)}
        if base:
            entry["baseline"] = {"name": name, **summarize(base)}
        objects.append(entry)
    return {"config": config, "objects": objects, "trials": [r.to_dict() for r in results]}


def markdown(report: dict[str, Any]) -> str:
    has_base = any("baseline" in o for o in report["objects"])
    head = ("| object | trials | success | 95 % CI | at the 1st attempt | failures by stage "
            "| max strain F1/F2/F3 [counts] | strain-limit breaches |")
    sep = "|---|---|---|---|---|---|---|---|"
    if has_base:
        head += " baseline success | baseline failures |"
        sep += "---|---|"
    lines = [head, sep]
    cfg = report.get("config", {})
    if "split" in cfg or "command_latency" in cfg:
        lines.insert(0, f"seed {cfg.get('seed')} ({cfg.get('split', '?')} trials), command latency "
                        f"{cfg.get('command_latency', 0.0):g} s, jitter {cfg.get('latency_jitter', 0.0):g}, "
                        f"controller {cfg.get('controller_rate', 500.0):g} Hz\n")
    for o in report["objects"]:
        fails = ", ".join(f"{k} {v}" for k, v in sorted(o["failures_by_stage"].items())) or "-"
        row = (f"| {o['name']} | {o['trials']} | {100 * o['success_rate']:.0f} % | "
               f"{100 * o['ci95'][0]:.0f}-{100 * o['ci95'][1]:.0f} % | "
               f"{100 * o.get('first_attempt_rate', o['success_rate']):.0f} % | {fails} | "
               f"{'/'.join(f'{x:.0f}' for x in o['max_strain'])} | {o.get('strain_limit_breaches', 0)} |")
        if has_base:
            b = o.get("baseline")
            if b:
                bf = ", ".join(f"{k} {v}" for k, v in sorted(b["failures_by_stage"].items())) or "-"
                row += f" {100 * b['success_rate']:.0f} % | {bf} |"
            else:
                row += " - | - |"
        lines.append(row)
    pm = cfg.get("perception")
    if pm:
        lines.insert(0, f"perceived model {pm.get('model')}: shape error {pm.get('shape_error_m')} m, surface "
                        f"error {pm.get('surface_error_m')} m, mass {'known' if pm.get('mass_known') else 'unknown'}\n")
    flips = [f"{o['name']} {o.get('flipped_to_failure', 0)}" for o in report["objects"] if o.get("flipped_to_failure")]
    if flips:
        lines.append("")
        lines.append("successes by the final pose alone that the stricter rule fails: " + ", ".join(flips))
    unchecked = [f"{o['name']} {o['unchecked_claims']} of {o['trials']}" for o in report["objects"]
                 if o.get("unchecked_claims")]
    if unchecked:
        lines.append("")
        lines.append("claimed with no check of the hold (too light for the wrist to weigh): " + ", ".join(unchecked))
    return "\n".join(lines)
