"""The controller: the robot's own model, the velocity-based operational-space
controller (paper Eq. 1-2), finger waypoint control and the grasping primitives.

It sees only the wire contract (hal.messages): never the simulator.
"""
