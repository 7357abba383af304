"""A goal that does not end by itself (the driver leaves ACTIVE, a cancel) still
reports what it measured: its metrics so far and the largest strain change of the
stage it was in (an evaluation counts strain-limit breaches from them)."""

import numpy as np

from grasp_hal.control.engine import Engine
from grasp_hal.evaluation.trials import trial_seed
from grasp_hal.services.loopback import Loopback
from grasp_hal.sim_driver.driver import SimDriver

#: the trials these tests pin were drawn with the simulator's exact object model
EXACT = {"model": "exact"}


def _run_until_grasping(lb: Loopback, s: float) -> str:
    goal = lb.start("pick_and_place")
    t_grasp = None
    while lb.driver.time() < 30.0:
        lb.tick()
        g = lb.engine._goal
        assert g is not None and g.id == goal, lb.engine.result(goal)
        if g.ctx.progress.get("stage_running") == "grasp":
            t_grasp = t_grasp if t_grasp is not None else lb.driver.time()
            if lb.driver.time() - t_grasp > s:
                return goal
    raise AssertionError("the grasp never ran")


def test_an_aborted_pick_and_place_keeps_its_metrics_and_the_grasps_strain() -> None:
    lb = Loopback(SimDriver(object="maglite"), Engine())
    lb.reset(object="maglite", seed=trial_seed(0, "maglite", 1), perception_error=EXACT)
    goal = _run_until_grasping(lb, 1.0)
    watch = lb.engine._goal.ctx.watches
    lb.hold("test")  # the driver leaves ACTIVE (as a tripped limit puts it in HOLD)
    for _ in range(3):
        lb.tick()
    r = lb.engine.result(goal)
    assert r is not None and r["stage"] == "aborted" and not r["success"]
    m = r["metrics"]
    assert m["stage_running"] == "grasp"
    assert m["stages"]["launch"]["success"] and m["stages"]["land"]["success"]
    # the grasp's own watch (fingertips on the table and the object): in the reply
    grasp_span = np.max([w.max_delta for w in watch], axis=0)
    assert np.max(grasp_span) > 50
    assert np.all(np.array(m["max_strain_delta"]) >= grasp_span - 1e-9)


def test_a_cancelled_primitive_keeps_the_strain_of_its_watch() -> None:
    lb = Loopback(SimDriver(object="maglite"), Engine())
    lb.reset(object="maglite", seed=trial_seed(0, "maglite", 1), perception_error=EXACT)
    goal = _run_until_grasping(lb, 0.5)
    lb.engine.cancel("test")
    for _ in range(3):
        lb.tick()
    r = lb.engine.result(goal)
    assert r["stage"] == "cancelled" and r["metrics"]["stage_running"] == "grasp"
    assert max(r["metrics"]["max_strain_delta"]) > 0
