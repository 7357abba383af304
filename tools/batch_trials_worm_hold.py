"""What-if: tools/batch_trials.py with a simulated hand whose stalled fingers keep
their force (the puck's setpoint is not reset to the finger's position), as the
BH-280's self-locking worm drives would. Not the project's model; an experiment.

    python tools/batch_trials_worm_hold.py hammer --n 16"""
import runpy, sys
import grasp_hal.sim_driver.hand_model as hm

_src = open(hm.__file__).read()
_old = "m.setpoint = pos  # the puck stops the move and holds"
assert _old in _src, "hand_model changed: update this experiment"
exec(compile(_src.replace(_old, "pass"), hm.__file__, "exec"), hm.__dict__)
import grasp_hal.sim_driver.driver as drv  # noqa: E402
drv.HandModel = hm.HandModel
sys.argv = ["batch_trials.py"] + sys.argv[1:]
runpy.run_path(str(__import__("pathlib").Path(__file__).with_name("batch_trials.py")), run_name="__main__")
