"""The primitives served by the controller, by name."""

from grasp_hal.control.primitives.baseline import baseline_pick_and_place
from grasp_hal.control.primitives.grasping import grasp
from grasp_hal.control.primitives.landing import land
from grasp_hal.control.primitives.launching import launch
from grasp_hal.control.primitives.moves import hand, joints, move
from grasp_hal.control.primitives.pick_place import pick_and_place
from grasp_hal.control.primitives.release import release
from grasp_hal.control.primitives.transport import lift, transport

PRIMITIVES = {
    "move": move,
    "joints": joints,
    "hand": hand,
    "launch": launch,
    "land": land,
    "grasp": grasp,
    "lift": lift,
    "transport": transport,
    "release": release,
    "pick_and_place": pick_and_place,
    "baseline_pick_and_place": baseline_pick_and_place,
}
