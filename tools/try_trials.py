import sys, numpy as np, time
from sim_driver.driver import SimDriver
from sim_driver.loopback import Loopback
from control.engine import Engine
obj = sys.argv[1]; seeds = [int(s) for s in sys.argv[2].split(",")]
mode = sys.argv[3] if len(sys.argv) > 3 else None
lb = Loopback(SimDriver(object=obj), Engine())
for seed in seeds:
    tr = lb.reset(object=obj, seed=seed)
    z0 = np.array(tr['true']['pos'])
    t = time.time()
    req = {"params": {"grasp_mode": mode}} if mode else {}
    r = lb.run('pick_and_place', req)
    p1 = lb.driver.object_pose()[0]
    st = r["metrics"].get("stages", {})
    durs = {k: round(v.get("duration_s", 0), 1) for k, v in st.items()}
    print(obj, seed, r['success'], r['stage'], r['reason'], 'wall %.1f sim %.1f' % (time.time()-t, r['duration_s']),
          'moved', np.round(p1 - z0, 3), 'payload', st.get('lift', {}).get('payload_n'), "impact", r["metrics"].get("impact_speed_mps"), durs)
    if len(sys.argv) > 4:
        for k, v in st.items(): print('   ', k, v)
