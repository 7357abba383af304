"""How fast the simulated robot runs: simulated seconds per wall-clock second.

The full scene (WAM arm, BH8-280 hand, table, one object) at the default
timestep, on one core, with the fingertips pressed on the table so that the
contact solver has work: first the physics alone (a bare ``mj_step`` loop with
the controls held), then the whole ``SimDriver.cycle()`` (hand model, the arm
command, sensing and noise) and ``cycle()`` + ``read()``.

    python benchmarks/sim_speed.py [--seconds 5] [--object hammer] [--json OUT]

Prints one JSON line.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from grasp_hal.hal.arm import ArmCommand  # noqa: E402
from grasp_hal.hal.hand import HandCommand, HandMode  # noqa: E402
from grasp_hal.sim_driver.driver import READY_HAND, SimDriver  # noqa: E402


def _one_core() -> str:
    """Pin this process to one CPU (the first it may use)."""
    try:
        cpus = sorted(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpus[0]})
        return f"pinned to cpu {cpus[0]}"
    except (AttributeError, OSError):
        return "not pinned"


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


class _PalmPress:
    """Gravity compensation + a Cartesian spring-damper on the palm: lowers the
    palm (kept palm-down) until the fingertips press on the table."""

    def __init__(self, d: SimDriver) -> None:
        self.d = d
        m = d.model
        self.site = m.site("hand/palm").id
        self.p_t = d.data.site_xpos[self.site].copy()
        self.r_t = d.data.site_xmat[self.site].reshape(3, 3).copy()
        self.jp, self.jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))

    def torque(self) -> np.ndarray:
        d, data = self.d, self.d.data
        mujoco.mj_jacSite(d.model, data, self.jp, self.jr, self.site)
        jp, jr = self.jp[:, d._arm_vadr], self.jr[:, d._arm_vadr]
        dq = data.qvel[d._arm_vadr]
        p, r = data.site_xpos[self.site], data.site_xmat[self.site].reshape(3, 3)
        rot_err = 0.5 * sum(np.cross(r[:, i], self.r_t[:, i]) for i in range(3))
        f = np.array([3000.0, 3000.0, 400.0]) * (self.p_t - p) - 60.0 * (jp @ dq)
        mom = 40.0 * rot_err - 2.0 * (jr @ dq)
        return data.qfrc_bias[d._arm_vadr] + jp.T @ f + jr.T @ mom - 0.5 * dq

    def cycle(self) -> None:
        self.d.arm.command_torque(ArmCommand(tau=self.torque()))
        self.d.cycle()


def land_on_table(d: SimDriver, depth: float = 0.02) -> int:
    """From the ready pose, lower the palm until a fingertip touches the table,
    then press `depth` [m] further (about 400 N/m * depth). Returns the contacts."""
    ctl = _PalmPress(d)
    inner, spread = 0.3, READY_HAND[3]
    d.hand.command(HandCommand(mode=(HandMode.POSITION,) * 4,
                               value=np.array([inner] * 3 + [spread])))
    for _ in range(250):
        ctl.cycle()
    table = d.model.geom("table").id
    start = ctl.p_t.copy()
    for k in range(1, 2001):  # down at 0.1 m/s at most 0.4 m
        ctl.p_t = start - np.array([0.0, 0.0, 0.4 * k / 2000])
        ctl.cycle()
        if any(table in (c.geom1, c.geom2) for c in d.data.contact[: d.data.ncon]):
            break
    else:
        raise RuntimeError("the fingertips never reached the table")
    touch = d.data.site_xpos[ctl.site].copy()
    for k in range(1, 201):
        ctl.p_t = touch - np.array([0.0, 0.0, depth * k / 200])
        ctl.cycle()
    for _ in range(250):
        ctl.cycle()
    return int(d.data.ncon)


def bench_physics(d: SimDriver, sim_seconds: float) -> dict:
    """A bare mj_step loop from the pressed state, controls held. The state is
    restored every 0.5 s of simulated time so the contacts persist (the copy is
    timed too; it is negligible)."""
    m = d.model
    snap = mujoco.MjData(m)
    mujoco.mj_copyData(snap, m, d.data)
    data = mujoco.MjData(m)
    mujoco.mj_copyData(data, m, snap)
    chunk = int(round(0.5 / m.opt.timestep))
    n = int(round(sim_seconds / m.opt.timestep))
    ncon = 0
    steps = 0
    t0 = time.perf_counter()
    while steps < n:
        k = min(chunk, n - steps)
        for _ in range(k):
            mujoco.mj_step(m, data)
            ncon += data.ncon
        steps += k
        mujoco.mj_copyData(data, m, snap)
    wall = time.perf_counter() - t0
    return {
        "sim_s_per_wall_s": round(steps * m.opt.timestep / wall, 2),
        "steps_per_s": round(steps / wall, 1),
        "mean_contacts": round(ncon / steps, 2),
        "sim_s": round(steps * m.opt.timestep, 3),
        "wall_s": round(wall, 3),
    }


def bench_driver(d: SimDriver, sim_seconds: float, with_read: bool) -> dict:
    """SimDriver.cycle() (optionally + read()) with the last arm torque held."""
    m = d.model
    n = int(round(sim_seconds / d.control_period))
    ncon = 0
    t0 = time.perf_counter()
    for _ in range(n):
        d.cycle()
        if with_read:
            d.read()
        ncon += d.data.ncon
    wall = time.perf_counter() - t0
    return {
        "sim_s_per_wall_s": round(n * d.control_period / wall, 2),
        "cycles_per_s": round(n / wall, 1),
        "steps_per_s": round(n * d.substeps / wall, 1),
        "mean_contacts": round(ncon / n, 2),
        "sim_s": round(n * d.control_period, 3),
        "wall_s": round(wall, 3),
        "timestep": m.opt.timestep,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per measurement")
    ap.add_argument("--object", default="hammer", help="library object on the table")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", metavar="OUT", help="also write the JSON result to this file")
    args = ap.parse_args(argv)
    if not (math.isfinite(args.seconds) and args.seconds > 0):
        ap.error("--seconds must be > 0")

    pinned = _one_core()
    d = SimDriver(object=args.object, seed=args.seed)  # default timestep and control period
    d.configure()
    d.reset_trial(args.object, seed=args.seed)
    d.activate()
    ncon = land_on_table(d)
    physics = bench_physics(d, args.seconds)
    driver_cycle = bench_driver(d, args.seconds, with_read=False)
    driver_cycle_read = bench_driver(d, args.seconds, with_read=True)
    result = {
        "benchmark": "sim_speed",
        "scene": f"WAM7 + BH8-280, table, {args.object}; fingertips pressed on the table",
        "contacts_at_start": ncon,
        "timestep": d.timestep,
        "control_period": d.control_period,
        "physics_mj_step": physics,
        "driver_cycle": driver_cycle,
        "driver_cycle_and_read": driver_cycle_read,
        "mujoco": mujoco.__version__,
        "python": platform.python_version(),
        "cpu": _cpu_name(),
        "cores": pinned,
    }
    line = json.dumps(result)
    print(line)
    if args.json:
        Path(args.json).write_text(line + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
