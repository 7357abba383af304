"""Per-tick trace of one fingertip during the grasp's closing: its gap to the
table, the contact force on its tip sphere and distal capsule, the palm's height
and vertical speed, the raw strains.

    python tools/trace_tip_hop.py [OBJ] [INDEX] [FINGER] [T0] [T1]   (default pen 0 F2 8.0 8.2)

Shows the hop of RESULTS.md (pen): each touch knocks the palm's descent back and
the tip lifts off while the arm recovers. The truth is read here only."""
import sys
from pathlib import Path
import mujoco
import numpy as np
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from control.engine import Engine
from evaluation.trials import trial_seed
from sim_driver.driver import SimDriver
from sim_driver.loopback import Loopback

a = sys.argv[1:] + [None] * 5
obj, idx, finger = a[0] or "pen", int(a[1] or 0), a[2] or "F2"
t_lo, t_hi = float(a[3] or 8.0), float(a[4] or 8.2)
lb = Loopback(SimDriver(object=obj), Engine())
lb.reset(object=obj, seed=trial_seed(0, obj, idx))
d, m = lb.driver, lb.driver.model
d.activate()
lb.tick()
g = lb.engine.start("pick_and_place", {})
t0 = d.time()
tip, dist, palm = m.geom(f"hand/{finger}/tip").id, m.geom(f"hand/{finger}/distal/g0").id, m.site("hand/palm").id
radius = float(m.geom_size[tip][0])
prev = None
while lb.engine.result(g) is None and d.time() - t0 < t_hi:
    lb.tick()
    t = d.time() - t0
    if t < t_lo:
        continue
    n_tip = n_dist = 0.0
    for i in range(d.data.ncon):
        c = d.data.contact[i]
        f = np.zeros(6)
        if tip in (c.geom1, c.geom2):
            mujoco.mj_contactForce(m, d.data, i, f)
            n_tip += f[0]
        elif dist in (c.geom1, c.geom2):
            mujoco.mj_contactForce(m, d.data, i, f)
            n_dist += f[0]
    pz = d.data.site_xpos[palm][2]
    vz = 0.0 if prev is None else (pz - prev) / d.control_period
    prev = pz
    gap = d.data.geom_xpos[tip][2] - radius - d.table.height_at(*d.data.geom_xpos[tip][:2])
    print(f"{t:.3f} gap {gap * 1000:6.2f} mm  N tip {n_tip:5.2f} distal {n_dist:5.2f}  "
          f"palm z {pz:.4f} vz {vz * 1000:6.1f} mm/s  strain {lb.state().robot.strain.raw}")
