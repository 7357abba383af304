"""Joint-limit margins through one in-process pick-and-place trial.

    python tools/joint_margins.py OBJ IDX [PARAMS_JSON]

Prints the outcome, the smallest distance of each joint from its limits over
the trial, and where the worst one was (the controller's own joint states; no
truth is read)."""
import sys, json, numpy as np
from grasp_hal.sim_driver.driver import SimDriver
from grasp_hal.services.loopback import Loopback
from grasp_hal.control.engine import Engine
from grasp_hal.evaluation.trials import trial_seed
from grasp_hal.hal.arm import WAM7_LIMITS
obj, idx = sys.argv[1], int(sys.argv[2])
eng = Engine()
lb = Loopback(SimDriver(object=obj), eng)
qs = []
orig = eng.step
def step(state):
    qs.append((state.robot.t, state.robot.arm.q.copy()))
    return orig(state)
eng.step = step
tr = lb.reset(object=obj, seed=trial_seed(0, obj, idx))
r = lb.run("pick_and_place", {"params": json.loads(sys.argv[3]) if len(sys.argv) > 3 else {}})
print(r["success"], r["stage"], r["reason"], [(a.get("stage"), a.get("reason")) for a in r.get("metrics", {}).get("attempts") or []])
Q = np.array([q for _, q in qs]); T = np.array([t for t, _ in qs])
lo, hi = WAM7_LIMITS.lower, WAM7_LIMITS.upper
margin = np.minimum(Q - lo, hi - Q)
print("min margin per joint", np.round(margin.min(0), 3).tolist())
j = int(np.argmin(margin.min(0))); k = int(np.argmin(margin[:, j]))
print("worst J%d at t=%.2f q=%s" % (j + 1, T[k], np.round(Q[k], 2).tolist()))
print("start q", np.round(Q[0], 2).tolist())
