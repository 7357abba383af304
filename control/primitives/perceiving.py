"""The perceived scene a primitive needs, and a fresh look it asks the perception source for."""

from __future__ import annotations

import numpy as np

from grasp_hal.control.goals import Action, Context
from grasp_hal.hal.messages import StateMsg


def need_perception(ctx: Context) -> None:
    if ctx.perception is None:
        from grasp_hal.control.params import ParamError

        raise ParamError("perceived: no perceived object pose in the request and none from the "
                         "perception topic (run sim/reset, or pass {\"perceived\": {\"pos\", \"quat\"}})")



def look_again(ctx: Context, state: StateMsg, wait_s: float):  # noqa: ANN201
    """Hold still and ask the perception source for a fresh look (Action.perceive).

    Waits `wait_s` of robot time whatever happens, so that the primitive goes on
    at the same tick however fast the answer comes (a lockstep trial stays the
    same trial); a look that comes later is not used. Returns (looked, state):
    looked is True when the goal's perception was replaced."""
    before = ctx.perception
    t0 = state.robot.t
    ctx.look_open = True
    try:
        state = yield Action(xdot=np.zeros(6), perceive=True)
        while state.robot.t - t0 < wait_s - 1e-9:
            state = yield Action(xdot=np.zeros(6))
    finally:
        ctx.look_open = False  # a later answer is dropped
    return ctx.perception is not before, state
