import sys, numpy as np
from grasp_hal.sim_driver.driver import SimDriver
from grasp_hal.services.loopback import Loopback
from grasp_hal.control.engine import Engine
obj=sys.argv[1]; seed=int(sys.argv[2]); mode = sys.argv[3] if len(sys.argv)>3 else 'envelop'
lb = Loopback(SimDriver(object=obj), Engine())
tr = lb.reset(object=obj, seed=seed)
print('true', np.round(tr['true']['pos'],3), 'perc', np.round(tr['perceived']['pos'],3))
d=lb.driver
def world():
    p,q = d.object_pose(); return p
for name in ['launch','land','grasp','lift']:
    r = lb.run(name, {"params": {"mode": mode}} if name=='grasp' else {}); print(name, r['success'], r['reason'], {k:v for k,v in r['metrics'].items() if k!='stages'})
    palm = d.data.site('hand/palm').xpos - np.array([0,0,0.346])
    print('   palm', palm.round(3), 'obj', world().round(3), 'tips', [ (d.data.site(f'hand/{f}/tip').xpos - np.array([0,0,0.346])).round(3).tolist() for f in ['F1','F2','F3']])
    print('   contacts', sorted(set((d.model.geom(c.geom1).name, d.model.geom(c.geom2).name) for c in d.data.contact[:d.data.ncon])))
    if not r['success']: break
