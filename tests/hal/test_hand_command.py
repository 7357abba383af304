"""HandCommand.same_as: what the driver (DriverCore) and the in-process loopback use
to skip a command the hand already has."""

import numpy as np

from grasp_hal.hal.hand import HandCommand, HandMode


def test_same_as_compares_every_field():
    a = HandCommand(mode=(HandMode.POSITION,) * 4, value=np.array([1.0, 1.0, 1.0, 0.0]))
    b = HandCommand(mode=(HandMode.POSITION,) * 4, value=np.array([1.0, 1.0, 1.0, 0.0]))
    assert a.same_as(a) and a.same_as(b) and not a.same_as(None)
    lower = HandCommand(mode=a.mode, value=a.value, max_torque=np.array([0.9, 1.8, 1.8, 1.0]))
    assert not a.same_as(lower)  # a new torque limit is a new command
    assert not a.same_as(HandCommand(mode=(HandMode.VELOCITY,) * 4, value=np.zeros(4)))
