"""What one control tick costs in Python, without Zenoh: a whole pick-and-place
in one process, in the service's lockstep order (`DriverCore.tick` with the sim
driver, the state encoded and decoded, `Engine.step`, the command encoded and
decoded), timing the driver's side and the controller's side of every tick.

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
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from control.engine import Engine  # noqa: E402
from control.perception import parse_perception  # noqa: E402
from hal.messages import decode_command, decode_state, encode_command, encode_state  # noqa: E402
from services.driver_core import CoreConfig, DriverCore  # noqa: E402
from sim_driver.driver import SimDriver  # noqa: E402


def run(object_name: str, seed: int, primitive: str = "pick_and_place") -> dict[str, Any]:
    d = SimDriver(object=object_name)
    d.configure()
    core = DriverCore(d, CoreConfig(clock="lockstep"))
    engine = Engine()
    trial = core.reset_trial(object=object_name, seed=seed)
    engine.perception = parse_perception({k: trial[k] for k in ("perceived", "surface", "spec", "object")})
    pc = time.perf_counter
    driver_s = controller_s = 0.0
    state = core.tick(None, 0.0)
    goal = None
    ticks = 0
    t_start = pc()
    while True:
        t0 = pc()
        payload = encode_state(state)  # driver: publish
        t1 = pc()
        cmd = encode_command(engine.step(decode_state(payload)))  # controller
        t2 = pc()
        if goal is None:  # as the controller node does: start the goal, arm the driver
            goal = engine.start(primitive, {})
            core.arm()
        state = core.tick(decode_command(cmd), 0.0)  # driver: apply, cycle, read, check
        t3 = pc()
        driver_s += (t1 - t0) + (t3 - t2)
        controller_s += t2 - t1
        ticks += 1
        result = engine.result(goal)
        if result is not None:
            break
    wall = pc() - t_start
    return {
        "benchmark": "tick_cost",
        "object": object_name,
        "seed": seed,
        "primitive": primitive,
        "success": bool(result["success"]),
        "stage": result["stage"],
        "simulated_s": round(result["duration_s"], 3),
        "ticks": ticks,
        "wall_s": round(wall, 3),
        "sim_s_per_wall_s": round(result["duration_s"] / wall, 2),
        "driver_us_per_tick": round(driver_s / ticks * 1e6, 1),
        "controller_us_per_tick": round(controller_s / ticks * 1e6, 1),
        "python": platform.python_version(),
    }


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
