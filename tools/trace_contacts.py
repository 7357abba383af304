"""Trace one pick-and-place in-process: every DT seconds (env DT, default 0.2) the
object's true position, the fingertip sites, the finger joints, status, breakaway
and raw strains, and which hand geoms touch the object or the table.

    python tools/trace_contacts.py OBJ INDEX [PARAMS_JSON] [SEED]

The truth is read here only, to look; the controller never sees it.
Used for the pen, hammer and cellphone analyses in RESULTS.md."""
import json, os, sys
from pathlib import Path
import numpy as np
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from grasp_hal.control.engine import Engine
from grasp_hal.evaluation.trials import trial_seed
from grasp_hal.sim_driver.driver import SimDriver
from grasp_hal.sim_driver.scene import ROBOT_BASE
from grasp_hal.services.loopback import Loopback

obj, idx = sys.argv[1], int(sys.argv[2])
params = json.loads(sys.argv[3]) if len(sys.argv) > 3 else {}
base = int(sys.argv[4]) if len(sys.argv) > 4 else 0
DT = float(os.environ.get("DT", "0.2"))
lb = Loopback(SimDriver(object=obj), Engine())
tr = lb.reset(object=obj, seed=trial_seed(base, obj, idx))
d, m = lb.driver, lb.driver.model
n = np.array(tr["surface"]["normal"])
sp = np.array(tr["surface"]["point"]) + np.array(ROBOT_BASE)  # world frame
below = d.table.height_at(sp[0], sp[1]) - sp[2]
print("true", np.round(tr["true"]["pos"], 3), "perceived", np.round(tr["perceived"]["pos"], 3),
      f"perceived surface {np.degrees(np.arccos(n[2])):.1f} deg off, {below * 100:.1f} cm below the table (under the object)")
g = lb.start("pick_and_place", {"params": params})
t0, last = d.time(), -1
while d.time() - t0 < 60:
    lb.tick()
    r = lb.engine.result(g)
    t = d.time() - t0
    if int(t / DT) != last or r is not None:
        last = int(t / DT)
        rs = lb.state().robot
        h = rs.hand
        touch = sorted({f"{m.geom(c.geom1).name.replace('hand/', '')}-{m.geom(c.geom2).name.replace('hand/', '')}"
                        for c in d.data.contact[:d.data.ncon]})
        tips = " ".join(str(np.round(d.data.site(f"hand/{f}/tip").xpos, 3)) for f in ("F1", "F2", "F3"))
        print(f"{t:5.1f} obj {np.round(d.object_pose()[0], 3)} tips {tips} | {touch}")
        print(f"      inner {np.round(h.inner, 2)} outer {np.round(h.outer, 2)} "
              f"status {[s.name[:3] for s in h.status[:3]]} breakaway {h.breakaway} strain {rs.strain.raw}")
    if r is not None:
        print(r["success"], r["stage"], r["reason"])
        break
