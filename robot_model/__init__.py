"""The robot's own description: the WAM's DH table, Barrett's mass properties,
the BH8-280's geometry, and the MJCF written from them.

The simulator builds its robot from this, and so does the controller for its
kinematics and dynamics: the controller's model is the robot alone (no world),
which would serve the real arm unchanged.
"""
