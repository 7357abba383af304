"""The geometric baseline the paper contrasts with (section 1, Fig. 3): go to the
perceived grasp pose with the fingertips kept clear of the table, close the
fingers by position control, lift, carry, lower to the perceived surface and
open. No landing, no force compliance. Same pre-shape as the compliant
sequence, so the two differ only in the use of contact.

The grasp pose is planned as a geometric planner would: the fingers close
until their tips meet the perceived object's sides; the palm is placed so
that at that closure the fingertips are at the object's mid-height (its widest
part for a cylinder), but never nearer the table than `clearance`, at the
closure or in the pre-shape (the planner's collision margin). A Maglite is
then pinched at its equator; a pen, 9 mm high, above it (the paper's point)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grasp_hal.control.goals import Action, Context, Outcome, Prim
from grasp_hal.control.params import param, parse
from grasp_hal.control.perception import cross_section
from grasp_hal.control.primitives.fingers import all_settled, finger_cmd
from grasp_hal.control.primitives.palm_motion import measure_free_force, move_to_pose
from grasp_hal.control.primitives.perceiving import need_perception
from grasp_hal.control.primitives.preshape import Preshape, choose_preshape, fingertip_offset, launch_pose
from grasp_hal.control.primitives.sensing import strain_spanned
from grasp_hal.control.primitives.transport import LiftParams, lifting


@dataclass(frozen=True)
class BaselineParams:
    clearance: float = param(0.01, 0.0, 0.1, "fingertips kept this far above the perceived surface [m]")
    close_inner: float = param(2.0, 0.5, 2.4, "position the fingers close to [rad]")
    finger_torque: float = param(1.5, 0.1, 1.8, "finger torque limit [N m]")
    offset: tuple = param((0.0, 0.12, 0.0), -0.6, 0.6, "carry by this [m]", size=3)
    lift_height: float = param(0.12, 0.01, 0.4, "lift height [m]")


def planned_hover(hy: float, hz: float, pre: Preshape, clearance: float) -> float:
    """Fingertip height above the surface in the pre-shape [m] for the planned grasp:
    at the closure where the tips reach the object's sides (half-width `hy` [m])
    they are at its mid-height (`hz` [m] above the surface), never lower than
    `clearance`, nor lower than that in the pre-shape."""
    inner_c = 2.2
    for cand in np.arange(pre.inner, 2.2, 0.01):
        if fingertip_offset(float(cand))[0] <= hy:
            inner_c = float(cand)
            break
    _, z_c = fingertip_offset(inner_c)
    tip_at_contact = max(hz, clearance)
    palm = max(tip_at_contact + z_c, clearance + pre.tip_depth)  # palm above the surface
    return palm - pre.tip_depth


def _section(per: dict) -> tuple[float, float]:
    """(half-width, mid-height above the surface) of the perceived object where the
    hand grasps it (at its centre of mass), from its parts; the bounding box if none."""
    parts = per.get("parts") or []
    ext = np.asarray(per["extent"], float)
    if not parts:
        return float(ext[1]), float(ext[2])
    w, lo, hi = cross_section(parts, float(per["com"][0]))
    bottom = min(p_lo[2] for p_lo, _ in parts)
    if w <= 0:
        return float(ext[1]), float(ext[2])
    return float(w), float((lo + hi) / 2 - bottom)


def baseline_pick_and_place(ctx: Context, raw: dict) -> Prim:
    p = parse(BaselineParams, raw)
    need_perception(ctx)
    # the baseline closes by position and watches no gauge; its fingers' strain is
    # measured all the same (from where they were at the start, in free air), so its
    # column's `max_strain` and strain-limit breaches compare with ours
    return (yield from strain_spanned(_baseline(ctx, p)))


def _baseline(ctx: Context, p: BaselineParams) -> Prim:
    state = yield Action()
    per = ctx.perception
    assert per is not None
    pre = choose_preshape(per["extent"])
    centre = per["pos"] + per["rot"] @ np.asarray(per["com"], float)
    n = per["surface_normal"]
    hy, hz = _section(per)
    hover = planned_hover(hy, hz, pre, p.clearance)
    pos, rot = launch_pose(centre, per["rot"], per["surface_point"], n, pre, hover,
                           current_x=ctx.robot.palm_pose().rot[:, 0])
    hand = finger_cmd((pre.inner,) * 3, pre.spread, 1.5, 1.0)
    ok = yield from move_to_pose(ctx, pos + n * 0.08, rot, speed=0.12, hand=hand, first=state, tol=0.01)
    if not ok:
        return Outcome(False, "approach", "could not reach the pre-grasp pose", {})
    # a planned trajectory ends where it ends: if the fingertips meet the table early
    # (perception error), the position controller stops there and the fingers close anyway
    reached = yield from move_to_pose(ctx, pos, rot, speed=0.06, timeout_s=6.0)
    state = yield from measure_free_force(ctx)  # the lift checks the payload against it
    state = yield Action(xdot=np.zeros(6), hand=finger_cmd((p.close_inner,) * 3, pre.spread, 1.0, p.finger_torque))
    t0 = state.robot.t
    while state.robot.t - t0 < 0.1 or not all_settled(state):
        if state.robot.t - t0 > 6:
            break
        state = yield Action(xdot=np.zeros(6))
    metrics: dict = {"final_inner": state.robot.hand.inner.tolist(), "grasp_pose_reached": bool(reached)}
    out = yield from lifting(ctx, LiftParams(height=p.lift_height), state)
    metrics.update(out.metrics)
    if not out.success:
        return Outcome(False, "lift", out.reason, metrics)
    state = yield Action(xdot=np.zeros(6))
    pose = ctx.robot.palm_pose()
    ok = yield from move_to_pose(ctx, pose.pos + np.array(p.offset), pose.rot, speed=0.1, first=state)
    pose = ctx.robot.palm_pose()
    ok = yield from move_to_pose(ctx, pose.pos - n * p.lift_height, pose.rot, speed=0.05)
    state = yield Action(xdot=np.zeros(6), hand=finger_cmd((pre.inner,) * 3, pre.spread, 1.0, 1.0))
    t0 = state.robot.t
    while state.robot.t - t0 < 0.1 or not all_settled(state):
        if state.robot.t - t0 > 4:
            break
        state = yield Action(xdot=np.zeros(6))
    pose = ctx.robot.palm_pose()
    yield from move_to_pose(ctx, pose.pos + n * 0.1, pose.rot, speed=0.08, first=state)
    return Outcome(True, "done", "", metrics)
