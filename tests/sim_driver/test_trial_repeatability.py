"""A trial is the same trial whether it is a robot's first or follows another.

The driver core in lockstep order, in one process (the service's path without
Zenoh). Before, a reset after an ACTIVE trial deactivated the driver *after*
placing the robot at READY, latching the hold at the settled posture (1e-7 rad
off READY) instead of READY itself: the second run of a seed drifted from the
first by that much, and `grasp-hal eval` with 2 workers ended a pipe trial one
tick later than with 1."""

import numpy as np

from grasp_hal.control.engine import Engine
from grasp_hal.control.perception import parse_perception
from grasp_hal.evaluation.trials import trial_seed
from grasp_hal.hal.messages import decode_command, decode_state, encode_command, encode_state
from grasp_hal.runtime.core_config import CoreConfig
from grasp_hal.runtime.driver_core import DriverCore
from grasp_hal.sim_driver.driver import SimDriver


def _run(core: DriverCore, engine: Engine, seed: int, ticks: int) -> list[bytes]:
    trial = core.reset_trial(object="pipe", seed=seed)
    engine.perception = parse_perception({k: trial[k] for k in ("perceived", "surface", "spec", "object")})
    state = core.tick(None, 0.0)
    goal, out = None, []
    for _ in range(ticks):
        out.append(encode_state(state))
        cmd = encode_command(engine.step(decode_state(out[-1])))
        if goal is None:
            goal = engine.start("launch", {})
            core.arm()
        state = core.tick(decode_command(cmd), 0.0)
    engine.cancel("test over")
    for _ in range(3):
        state = core.tick(decode_command(encode_command(engine.step(decode_state(encode_state(state))))), 0.0)
    return out


def _physical(payload: bytes) -> list:
    s = decode_state(payload).robot
    return [s.t, s.arm.q.tolist(), s.arm.dq.tolist(), s.hand.inner.tolist(), list(s.strain.raw),
            s.ft.force.tolist()]


def test_a_seed_runs_the_same_first_and_after_another_trial():
    d = SimDriver(object="pipe")
    d.configure()
    core, engine = DriverCore(d, CoreConfig(clock="lockstep")), Engine()
    seed = trial_seed(0, "pipe", 1)
    first = _run(core, engine, seed, 800)
    _run(core, engine, trial_seed(0, "pipe", 2), 800)  # another trial in between
    again = _run(core, engine, seed, 800)
    a, b = [_physical(x) for x in first], [_physical(x) for x in again]
    diverged = next((i for i, (x, y) in enumerate(zip(a, b, strict=True)) if x != y), None)
    assert diverged is None, f"tick {diverged}: {np.array(a[diverged][1])} vs {np.array(b[diverged][1])}"
