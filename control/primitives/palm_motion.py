"""The palm's motion generators the primitives compose: a (guarded) move to a pose, holding still,
the empty hand's wrist force, and station keeping along a compliant axis."""

from __future__ import annotations

from collections.abc import Callable, Generator

import numpy as np

from grasp_hal.control import _fast
from grasp_hal.control.goals import Action, Context
from grasp_hal.control.osc import pose_error
from grasp_hal.control.primitives.sensing import ForceFilter, PayloadSupport, states_in
from grasp_hal.hal.hand import HandCommand
from grasp_hal.hal.messages import StateMsg


class GuardTripped(RuntimeError):
    """A guarded move met something (raised out of `move_to_pose`)."""


def move_to_pose(ctx: Context, pos_d: np.ndarray, rot_d: np.ndarray, *, speed: float = 0.10,
                 ang_speed: float = 0.5, tol: float = 0.004, ang_tol: float = 0.02,
                 timeout_s: float = 20.0, hand: HandCommand | None = None,
                 first: StateMsg | None = None, i_limit: float = 0.02,
                 i_after_cap: bool = False, gain: float = 4.0,
                 support: PayloadSupport | None = None,
                 guard: Callable[[StateMsg], bool] | None = None,
                 record: str | None = None, accel: float = 0.0) -> Generator[Action, StateMsg, bool]:
    """Servo the palm to (pos_d, rot_d) with a saturated P law on the velocity screw.

    The integral (clipped to `i_limit`) takes up what the velocity loop leaves,
    e.g. a payload's weight; with `i_after_cap` it is added after the speed cap,
    so a heavy payload cannot stall the hand with the capped demand, and it
    integrates only while the P demand is under the cap (no wind-up over a long
    move: the hand moves at `speed`). `gain` [1/s]
    sets how fast the last centimetres close (time constant 1/gain). `support`
    carries a held payload's weight. `guard(state)` True stops the move by
    raising GuardTripped (a guarded move). `record` names the stage whose time series
    gets a row per tick (palm position, commanded speed, raw strains, finger angles
    and status, the payload the arm carries). `accel` > 0 [m/s^2] ramps the speed cap
    up from zero at the start (a held object is not jerked; the stop is the P law's
    exponential approach, `gain` * speed at most)."""
    state = first if first is not None else (yield Action(hand=hand))
    t0 = state.robot.t
    k, ki = gain, 1.5
    integral = np.zeros(6)
    while True:
        pose = ctx.robot.palm_pose()
        e = pose_error(pose.pos, pose.rot, pos_d, rot_d)
        if _fast.norm(e[:3]) < tol and _fast.norm(e[3:]) < ang_tol:
            return True
        if state.robot.t - t0 > timeout_s:
            return False
        if guard is not None and guard(state):
            raise GuardTripped("contact")
        # the integral takes up what the velocity loop leaves (e.g. a payload's weight);
        # with i_after_cap only where the P demand is under the cap (conditional
        # integration): integrating a long move's error drove the hand at up to
        # speed + ki * i_limit (a transport asked for 0.10 m/s ran at 0.15-0.25 m/s
        # and stopped hard at the destination, shaking a cellphone out of the hand)
        if i_after_cap:
            de = e * ctx.dt
            if _fast.norm(k * e[:3]) > speed:
                de[:3] = 0.0
            if _fast.norm(k * e[3:]) > ang_speed:
                de[3:] = 0.0
            integral = _fast.clip(integral + de, -i_limit, i_limit)
            v, w = k * e[:3], k * e[3:]
        else:
            integral = _fast.clip(integral + e * ctx.dt, -i_limit, i_limit)
            v = k * e[:3] + ki * integral[:3]
            w = k * e[3:] + ki * integral[3:]
        nv, nw = _fast.norm(v), _fast.norm(w)
        cap = speed if accel <= 0 else min(speed, accel * (state.robot.t - t0 + ctx.dt))
        if nv > cap:
            v *= cap / nv
        if nw > ang_speed:
            w *= ang_speed / nw
        if i_after_cap:
            v = v + ki * integral[:3]
            w = w + ki * integral[3:]
        load = support.update(state, ctx.robot.ft_rotation()) if support is not None else None
        if record is not None:
            h = state.robot.hand
            ctx.record(t=state.robot.t, stage=record, pos=pose.pos, v=float(_fast.norm(v)),
                       strain_raw=list(state.robot.strain.raw), inner=h.inner,
                       status=[int(s) for s in h.status[:3]],
                       payload_n=None if load is None else float(load[2]))
        state = yield Action(xdot=np.concatenate([v, w]), hand=hand, load=load)
        hand = None


def hold_for(seconds: float, hand: HandCommand | None = None,
             first: StateMsg | None = None, support: PayloadSupport | None = None,
             ctx: Context | None = None) -> Generator[Action, StateMsg, StateMsg]:
    state = first if first is not None else (yield Action(hand=hand))
    t0 = state.robot.t
    while state.robot.t - t0 < seconds:
        load = support.update(state, ctx.robot.ft_rotation()) if support is not None and ctx is not None else None
        state = yield Action(xdot=np.zeros(6), hand=hand, load=load)
        hand = None
    return state


def measure_free_force(ctx: Context) -> Generator[Action, StateMsg, StateMsg]:
    """Hold still, then store the empty hand's wrist force (base frame) in
    ctx.memory["f_free"]: the reference the lift and the release weigh the payload by."""
    ff = ForceFilter(ctx.dt, cutoff_hz=5.0)
    state = yield from hold_for(0.3)
    acc = []
    n = states_in(ctx.dt, 0.1)
    for _ in range(n):
        acc.append(ff.update(state, ctx.robot.ft_rotation()))
        state = yield Action(xdot=np.zeros(6))
    ctx.memory["f_free"] = np.mean(acc[n // 2:], axis=0)  # the filter settled
    return state


def station_keep(robot, pos0: np.ndarray, rot0: np.ndarray, axis: np.ndarray,  # noqa: ANN001
                 k_pos: float = 2.0, k_rot: float = 2.0, max_speed: float = 0.04) -> np.ndarray:
    """Velocity screw that holds the palm where it was (`pos0`, `rot0`) in every direction
    but the compliant `axis` [unit vector]: the paper's compliant screws are zero there,
    and a pure velocity command lets the arm creep (model error, payload, friction at the
    fingertips). A proportional correction keeps them zero in position, not only in rate."""
    pose = robot.palm_pose()
    e = pose_error(pose.pos, pose.rot, pos0, rot0)
    et = e[:3] - np.dot(e[:3], axis) * axis
    v = k_pos * et
    nv = _fast.norm(v)
    if nv > max_speed:
        v *= max_speed / nv
    return np.concatenate([v, _fast.clip(k_rot * e[3:], -0.2, 0.2)])
