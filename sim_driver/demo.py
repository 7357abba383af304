"""A sim-only demo: one pick-and-place in one process (no Zenoh), through the
same controller Engine and the same encoded messages the service uses."""

from __future__ import annotations

import json
import sys
import time

import numpy as np


def run_demo(obj: str = "pipe", seed: int = 0) -> int:
    from control.engine import Engine
    from sim_driver.driver import SimDriver
    from sim_driver.loopback import Loopback

    lb = Loopback(SimDriver(object=obj), Engine())
    trial = lb.reset(object=obj, seed=seed)
    start = np.array(trial["true"]["pos"])
    t0 = time.monotonic()
    reply = lb.run("pick_and_place", {})
    end, _ = lb.driver.object_pose()
    moved = (end - start).tolist()
    # scored from the simulator's truth, which the controller never saw
    placed = bool(reply["success"]) and np.linalg.norm(np.array(moved[:2])) > 0.05 and abs(moved[2]) < 0.02
    out = {"object": obj, "seed": seed, "reply": reply, "object_moved_m": moved,
           "placed": placed, "wall_s": time.monotonic() - t0}
    print(json.dumps(out, indent=1, default=float))
    return 0 if placed else 1


if __name__ == "__main__":
    sys.exit(run_demo(*(sys.argv[1:2] or ["pipe"])))
