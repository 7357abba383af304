"""A pick and place's recovery: which failures leave the hand free to try again, and the back-off
that frees it for another launch."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from grasp_hal.control import _fast
from grasp_hal.control.goals import Action, Context, Outcome
from grasp_hal.control.primitives.fingers import finger_cmd
from grasp_hal.control.primitives.palm_motion import GuardTripped, move_to_pose
from grasp_hal.control.primitives.preshape import fingertip_offset
from grasp_hal.control.primitives.sensing import ForceFilter, StrainWatch, states_in
from grasp_hal.hal.strain import STRAIN_LIMIT

if TYPE_CHECKING:
    from grasp_hal.control.primitives.pick_place import PickPlaceParams


def retryable(stage: str, out: Outcome) -> bool:
    """A failure that leaves the object on the table and the hand free: a landing
    that turned the palm too far or found no surface, a grasp that closed on
    nothing, a lift that feels no payload. Not a limit, a fault or a timeout."""
    if stage == "grasp":
        return "missed" in out.reason or "closed on nothing" in out.reason
    if stage == "land":  # a fingertip landed on the object, and the palm turned about it
        return out.reason.startswith(("palm tilted", "no contact of all fingers"))
    return stage == "lift" and out.reason.startswith("object not held")


def back_off(ctx: Context, p: PickPlaceParams, state, metrics: dict):  # noqa: ANN001, ANN202
    """Free the hand for another launch: back down to just above where it grasped if
    it lifted (a part still held touches down), rise by the pre-shape's extra reach
    so the opening fingertips stay off the surface, open to the pre-shape, rise
    clear. Strain and wrist force are watched throughout. Returns (why not, state):
    why is "" when the hand is free."""
    robot = ctx.robot
    per = ctx.perception
    assert per is not None
    n = np.asarray(per["surface_normal"], float)
    rot = robot.palm_pose().rot.copy()
    grasp_pos = ctx.memory.get("grasp_palm_pos")
    pre = ctx.memory.get("preshape")
    inner = pre.inner if pre is not None else 0.7
    ff = ForceFilter(ctx.dt)
    sw = ctx.watch(StrainWatch(p.backoff_strain, 4095.0, ctx.dt))
    f0 = np.zeros(3)
    n_ref = states_in(ctx.dt, 0.03)
    for _ in range(n_ref):
        f0 = ff.update(state, robot.ft_rotation()).copy()
        sw.record_ref(state, n_ref)
        state = yield Action(xdot=np.zeros(6))

    def touched(s) -> bool:  # noqa: ANN001
        sw.update(s)
        return bool(sw.contact.any() or _fast.norm(ff.update(s, robot.ft_rotation()) - f0) > p.backoff_force)

    def report(why: str = "") -> str:
        metrics["max_strain_delta"] = list(np.maximum(metrics.get("max_strain_delta", [0.0] * 3), sw.max_delta))
        metrics["attempts"][-1]["backoff_max_strain_delta"] = sw.max_delta.tolist()
        return why

    # how much deeper the fingertips reach at the pre-shape than now (the palm fixed)
    extra = max(0.0, fingertip_offset(inner)[1] - float(np.mean(
        (robot.fingertips() - robot.palm_pose().pos) @ robot.palm_pose().rot[:, 2])))
    here = robot.palm_pose().pos
    if grasp_pos is not None and float(np.dot(here - grasp_pos, n)) > extra + p.backoff_clearance + 0.01:
        target = np.asarray(grasp_pos) + n * (extra + p.backoff_clearance)
        try:  # lifted: back down, guarded
            yield from move_to_pose(ctx, target, rot, speed=0.05, timeout_s=8.0, guard=touched)
        except GuardTripped:
            pass
    else:  # on the surface (a grasp that closed on nothing): up by the extra reach first
        target = here + n * (extra + p.backoff_clearance)
        yield from move_to_pose(ctx, target, rot, speed=0.05, tol=0.003, timeout_s=4.0)
    state = yield Action(xdot=np.zeros(6))
    if float(np.max(sw.max_delta)) > STRAIN_LIMIT:
        return report("strain above the limit while backing off"), state
    hand = finger_cmd((inner,) * 3, state.robot.hand.spread, 0.8, 1.0)
    t0 = state.robot.t
    while state.robot.t - t0 < 1.2:  # open, watching the strain
        sw.update(state)
        if float(np.max(sw.max_delta)) > STRAIN_LIMIT:
            return report("strain above the limit while opening"), state
        state = yield Action(xdot=np.zeros(6), hand=hand)
        hand = None
    ok = yield from move_to_pose(ctx, robot.palm_pose().pos + n * p.backoff_rise, rot, speed=0.08,
                                 tol=0.01, timeout_s=4.0)
    state = yield Action(xdot=np.zeros(6))
    for k in ("grasp_palm_pos", "grasp_motor", "grasp_closed", "support", "f_free", "strain_governor"):
        ctx.memory.pop(k, None)  # the next attempt's own
    return report("" if ok else "could not rise clear of the object"), state
