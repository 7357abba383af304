"""Render the scene after each named primitive, in-process, side by side, to /tmp/r.png.

    python tools/render_stages.py OBJ SEED GRASP_MODE launch,land,grasp,lift [AZIMUTH]   (env ELEV, default -20)

For looking at a trial; the camera looks at the object's true position (the
truth read only here, never by the controller). Needs MUJOCO_GL=egl (set here)."""
import os, sys; os.environ["MUJOCO_GL"]="egl"
import numpy as np, mujoco, imageio
from grasp_hal.sim_driver.driver import SimDriver
from grasp_hal.services.loopback import Loopback
from grasp_hal.control.engine import Engine
obj=sys.argv[1]; seed=int(sys.argv[2]); mode=sys.argv[3]; stages=sys.argv[4].split(',')
lb = Loopback(SimDriver(object=obj), Engine())
tr = lb.reset(object=obj, seed=seed)
d=lb.driver
frames=[]
for name in stages:
    r = lb.run(name, {"params": {"mode": mode}} if name=='grasp' else {}); print(name, r['success'], r['reason'])
    with mujoco.Renderer(d.model, 480, 640) as ren:
        cam = mujoco.MjvCamera(); cam.lookat[:] = d.data.body('object').xpos; cam.distance=0.45; cam.azimuth=float(sys.argv[5]) if len(sys.argv)>5 else 120; cam.elevation=float(os.environ.get("ELEV","-20"))
        ren.update_scene(d.data, cam); frames.append(ren.render())
img = np.concatenate(frames, axis=1) if len(frames)<4 else np.concatenate([np.concatenate(frames[:2],1), np.concatenate(frames[2:4],1)],0)
imageio.imwrite('/tmp/r.png', img); print('ok')
