"""Trials per minute of `grasp-hal eval` with 1, 2, ... workers: the same trials
(one object, the same seed) run through the service once per worker count, one
after the other, each its own `grasp-hal eval` process and stacks.

    python benchmarks/throughput.py [--object hammer] [--trials 12] [--workers 1,2,3] [--json OUT]

Each line is the report's own figure (`config.trials_per_minute`: trials over
the wall time from the first to the last trial, stacks' start-up excluded), with
its successes and whether the outcomes match the first worker count's trial by
trial (they should: a result does not depend on the worker count). The issue's
target: 100 trials in 5 minutes, 20 per minute. Prints one JSON line.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]


def _outcomes(report: dict[str, Any]) -> list[tuple[Any, ...]]:
    return sorted((t["index"], t["success"], t["stage"], round(t["sim_s"], 3)) for t in report["trials"])


def run(object_name: str, trials: int, seed: int, workers: list[int]) -> dict[str, Any]:
    rows = []
    first: list[tuple[Any, ...]] | None = None
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p))
    with tempfile.TemporaryDirectory() as tmp:
        for k in workers:
            out = Path(tmp) / f"w{k}.json"
            cmd = [sys.executable, "-m", "grasp_hal", "eval", "--object", object_name,
                   "--trials", str(trials), "--seed", str(seed), "--workers", str(k), "--json", str(out)]
            proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
            if proc.returncode != 0 or not out.exists():
                rows.append({"workers": k, "error": proc.stderr[-1500:]})
                continue
            report = json.loads(out.read_text())
            cfg = report["config"]
            got = _outcomes(report)
            first = first if first is not None else got
            rows.append({
                "workers": k,
                "trials": len(report["trials"]),
                "successes": sum(t["success"] for t in report["trials"]),
                "trials_per_minute": round(cfg["trials_per_minute"], 2),
                "trials_wall_s": round(cfg["trials_wall_s"], 1),
                "mean_sim_s": round(sum(t["sim_s"] for t in report["trials"]) / len(report["trials"]), 2),
                "same_outcomes_as_first": got == first,
            })
    return {"benchmark": "throughput", "object": object_name, "seed": seed, "target_trials_per_minute": 20.0,
            "cpus": os.cpu_count(), "python": platform.python_version(), "runs": rows}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--object", default="hammer")
    ap.add_argument("--trials", type=int, default=12)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", default="1,2,3", help="worker counts, comma-separated")
    ap.add_argument("--json", metavar="OUT", help="also write the JSON result to this file")
    args = ap.parse_args(argv)
    try:
        workers = [int(x) for x in args.workers.split(",")]
    except ValueError:
        ap.error("--workers: expected counts like 1,2,3")
    if any(k < 1 for k in workers) or args.trials < 1:
        ap.error("--workers and --trials: at least 1")
    line = json.dumps(run(args.object, args.trials, args.seed, workers))
    print(line)
    if args.json:
        Path(args.json).write_text(line + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
