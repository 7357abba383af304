"""In-process batch of pick-and-place trials (no Zenoh), scored like `grasp-hal eval`.

    python tools/batch_trials.py OBJ[,OBJ..] [--modes pinch,envelop] [--n 5] [--start 0] [--seed 0]

For quick experiments while tuning: the Loopback runs each trial on the driver
process's own core in the service's order, so a trial here is the service's
(the same seed gives the same reply); the evaluation of record is `grasp-hal eval`
through the service. The truth is read only here, to score, never by the controller."""
import argparse, json, time
import numpy as np
from grasp_hal.sim_driver.driver import SimDriver
from grasp_hal.services.loopback import Loopback
from grasp_hal.control.engine import Engine
from grasp_hal.evaluation.trials import PLACE_TOLERANCE_M, REST_TOLERANCE_M, DEFAULT_OFFSET, trial_seed

ap = argparse.ArgumentParser()
ap.add_argument("objects")
ap.add_argument("--modes", default="")
ap.add_argument("--n", type=int, default=5)
ap.add_argument("--start", type=int, default=0)
ap.add_argument("--seed", type=int, default=0)
ap.add_argument("--indices", default="", help="comma-separated trial indices instead of --start/--n")
ap.add_argument("--primitive", default="pick_and_place")
ap.add_argument("--perception-error", default="", help="JSON, as grasp-hal eval's (default the paper's)")
ap.add_argument("--params", default="{}", help="pick_and_place params (JSON), e.g. '{\"grasp\": {\"f_attract\": 4}}'")
ap.add_argument("--driver", choices=["sim", "emulator"], default="sim",
                help="emulator: the Barrett driver on the emulated WAM (with its attendant)")
ap.add_argument("--driver-config", default="{}", help="extra driver config (JSON), e.g. '{\"hand_period\": 0.008}'")
a = ap.parse_args()


def make_driver(obj):
    extra = json.loads(a.driver_config)
    if a.driver == "sim":
        return SimDriver(object=obj, **extra)
    from grasp_hal.hal.driver import create_driver
    options = {"attendant": True, "sim": {"object": obj}, **extra.pop("can_bus_options", {})}
    return create_driver("barrett", can_bus="emulator", can_bus_options=options, **extra)


for obj in a.objects.split(","):
    lb = Loopback(make_driver(obj), Engine())
    for mode in (a.modes.split(",") if a.modes else [None]):
        ok = 0
        indices = [int(x) for x in a.indices.split(",")] if a.indices else range(a.start, a.start + a.n)
        for i in indices:
            seed = trial_seed(a.seed, obj, i)
            tr = lb.reset(object=obj, seed=seed, **({"perception_error": json.loads(a.perception_error)} if a.perception_error else {}))
            z0 = np.array(tr["true"]["pos"])
            t = time.time()
            params = dict(json.loads(a.params), **({"grasp_mode": mode} if mode else {}))
            r = lb.run(a.primitive, {"params": params})
            moved = lb.driver.object_pose()[0] - z0
            err = float(np.linalg.norm(moved[:2] - np.array(DEFAULT_OFFSET)[:2]))
            placed = err < PLACE_TOLERANCE_M and abs(moved[2]) < REST_TOLERANCE_M
            good = bool(r["success"]) and placed
            ok += good
            st = r["metrics"].get("stages", {})
            print(f"{obj:12s} {mode or '-':8s} {i:3d} {'OK ' if good else 'BAD'} {r['stage']:9s} "
                  f"att {len(r['metrics'].get('attempts', []))} "
                  f"err {err:.3f} dz {moved[2]:+.3f} sim {r['duration_s']:.1f} wall {time.time() - t:.1f} "
                  f"strain {np.max(r['metrics'].get('max_strain_delta', [0])):.0f} {r['reason'][:70]}", flush=True)
        print(f"== {obj} {mode}: {ok}/{len(indices)}", flush=True)
    lb.driver.shutdown()
