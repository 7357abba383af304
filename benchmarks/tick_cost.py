"""What one control tick costs in Python, without Zenoh: a whole pick-and-place
in one process, in the service's lockstep order (`DriverCore.tick` with the sim
driver, the state encoded and decoded, `Engine.step`, the command encoded and
decoded), timing the driver's side, the controller's side and the physics
(`mujoco.mj_step`, part of the driver's side) of every tick. The same
measurement is the in-process floor of `grasp-hal bench lockstep`.

The difference between these figures and the service's (`grasp-hal demo`,
`grasp-hal bench loop`) is the transport: Zenoh, the wake-ups of the processes
and what the machine's other load costs them.

    python benchmarks/tick_cost.py [--object hammer] [--seed 1] [--json OUT]

Prints one JSON line.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from grasp_hal.services.bench import run_in_process  # noqa: E402


def run(object_name: str, seed: int, primitive: str = "pick_and_place") -> dict[str, Any]:
    out = {"benchmark": "tick_cost", **run_in_process(object_name, seed, primitive)}
    out["python"] = platform.python_version()
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--object", default="hammer")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--json", metavar="OUT", help="also write the JSON result to this file")
    args = ap.parse_args(argv)
    line = json.dumps(run(args.object, args.seed))
    print(line)
    if args.json:
        Path(args.json).write_text(line + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
