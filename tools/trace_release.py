"""Trace of one pick-and-place's transport and release at 25 Hz: the object's
position in the palm frame and over the table, the palm's height, the lowest
fingertip's gap to the table, the finger angles, whether the object touches the
table, and the release's own series (f_n, v_n).

    python tools/trace_release.py [OBJ] [INDEX] [PARAMS_JSON]   (default maglite 76 {})

For the Maglite's placement tail (RESULTS.md): where the object leaves the
fingers and how far it rolls. The truth is read here only."""
import json
import sys
from pathlib import Path

import mujoco
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from grasp_hal.control.engine import Engine  # noqa: E402
from grasp_hal.evaluation.trials import DEFAULT_OFFSET, trial_seed  # noqa: E402
from grasp_hal.sim_driver.driver import SimDriver  # noqa: E402
from grasp_hal.services.loopback import Loopback  # noqa: E402

a = sys.argv[1:] + [None] * 3
obj, idx = a[0] or "maglite", int(a[1] or 76)
params = json.loads(a[2] or "{}")
lb = Loopback(SimDriver(object=obj), Engine())
tr = lb.reset(object=obj, seed=trial_seed(0, obj, idx))
d, m = lb.driver, lb.driver.model
z0 = np.array(tr["true"]["pos"])
g = lb.start("pick_and_place", {"params": params})
t0 = d.time()
palm = m.site("hand/palm").id
tips = [m.geom(f"hand/F{i}/tip").id for i in (1, 2, 3)]
radius = float(m.geom_size[tips[0]][0])
obj_bodies = {b for b in range(m.nbody) if m.body(b).name.startswith("object")}
k = 0
while lb.engine.result(g) is None and d.time() - t0 < 120:
    lb.tick()
    k += 1
    stage = lb.engine._goal.ctx.memory.get("_stage") if lb.engine._goal else None
    if stage not in ("lift", "transport", "release") or k % 20:
        continue
    p, q = d.object_pose()
    qa = d._obj_qadr
    R = d.data.site_xmat[palm].reshape(3, 3)
    rel = R.T @ (d.data.qpos[qa:qa + 3] - d.data.site_xpos[palm])  # object origin in the palm frame
    Ro = np.zeros(9)
    mujoco.mju_quat2Mat(Ro, q)
    axis = Ro.reshape(3, 3)[:, 0]  # the object's long axis (world)
    gaps = [d.data.geom_xpos[t][2] - radius - d.table.height_at(*d.data.geom_xpos[t][:2]) for t in tips]
    on_table = any(
        (m.geom_bodyid[c.geom1] in obj_bodies) != (m.geom_bodyid[c.geom2] in obj_bodies)
        and "table" in (m.geom(c.geom1).name + m.geom(c.geom2).name)
        for c in d.data.contact[: d.data.ncon])
    h = lb.state().robot.hand
    ser = lb.engine._goal.ctx.series.get(stage, {})
    last = {c: ser[c][-1] for c in ("f_n", "v_n", "v") if ser.get(c)}
    moved = p - z0
    err = np.linalg.norm(moved[:2] - np.array(DEFAULT_OFFSET)[:2])
    print(f"{d.time() - t0:6.2f} {stage:9s} obj/palm {np.round(rel * 1000, 1)} mm axis {np.round(axis, 2)}  obj z {p[2]:.4f} "
          f"err {err * 100:4.1f} cm  palm z {d.data.site_xpos[palm][2]:.4f}  tip gaps "
          f"{np.round(np.array(gaps) * 1000, 1)} mm  inner {np.round(h.inner, 2)}  "
          f"{'TABLE' if on_table else '     '} {json.dumps({c: round(v, 3) for c, v in last.items()})}")
r = lb.engine.result(g)
print("result", r["success"], r["stage"], r["reason"], json.dumps(r["metrics"].get("stages", {}).get("release", {})))
