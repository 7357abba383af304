"""Simple primitives: move the palm to a pose, move the joints, set the fingers."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grasp_hal.control import _fast
from grasp_hal.control.goals import Action, Context, Outcome, Prim
from grasp_hal.control.params import param, parse
from grasp_hal.control.primitives.fingers import all_settled, finger_cmd
from grasp_hal.control.primitives.palm_motion import move_to_pose
from grasp_hal.robot_model.rotations import normalized_quat_to_mat


@dataclass(frozen=True)
class MoveParams:
    pos: tuple = param((0.55, 0.0, -0.10), -1.5, 1.5, "palm position [m, base frame]", size=3)
    quat: tuple = param((0.0, 0.0, 1.0, 0.0), -1.0, 1.0, "palm orientation (w, x, y, z)", size=4)
    speed: float = param(0.10, 0.005, 0.5, "linear speed [m/s]")
    timeout_s: float = param(20.0, 0.5, 120.0, "give up after [s]")


def move(ctx: Context, raw: dict) -> Prim:
    p = parse(MoveParams, raw)
    q = np.array(p.quat)
    if _fast.norm(q) < 0.5:
        from grasp_hal.control.params import ParamError

        raise ParamError("params.quat: must be a unit quaternion")
    if _fast.norm(np.array(p.pos)) > 1.1:
        from grasp_hal.control.params import ParamError

        raise ParamError(f"params.pos: {list(p.pos)} is out of the arm's reach (1.1 m from the shoulder)")
    state = yield Action()
    ok = yield from move_to_pose(ctx, np.array(p.pos), normalized_quat_to_mat(q), speed=p.speed,
                                 timeout_s=p.timeout_s, first=state)
    err = float(_fast.norm(ctx.robot.palm_pose().pos - np.array(p.pos)))
    return Outcome(ok, "move", "" if ok else "did not reach the pose in time", {"position_error_m": err})


@dataclass(frozen=True)
class JointsParams:
    q: tuple = param((0.0, 0.7, 0.0, 2.0, 0.0, 0.4, 0.0), -3.0, 3.2, "joint goals J1..J7 [rad]", size=7)
    speed: float = param(0.5, 0.05, 2.0, "fastest joint's speed [rad/s]")
    gain: float = param(4.0, 0.5, 20.0, "approach rate of the last radians [1/s] (time constant 1/gain)")
    tol: float = param(0.005, 0.0005, 0.1, "done when every joint is this close [rad]")
    timeout_s: float = param(20.0, 0.5, 120.0, "give up after [s]")


def joints(ctx: Context, raw: dict) -> Prim:
    """A joint-space move: joint velocities on a saturated P law toward `q`, tracked by
    Eq. 2 (computed torque with velocity feedback), the fastest joint at `speed`."""
    from grasp_hal.hal.arm import WAM7_LIMITS

    p = parse(JointsParams, raw)
    goal = np.array(p.q)
    outside = [f"J{i + 1}" for i in range(7) if not WAM7_LIMITS.lower[i] <= goal[i] <= WAM7_LIMITS.upper[i]]
    if outside:
        from grasp_hal.control.params import ParamError

        raise ParamError(f"params.q: {', '.join(outside)} outside the joint range "
                         f"{WAM7_LIMITS.lower.round(2).tolist()}..{WAM7_LIMITS.upper.round(2).tolist()} rad")
    state = yield Action()
    t0 = state.robot.t
    while True:
        e = goal - state.robot.arm.q
        if np.abs(e).max() < p.tol:
            break
        if state.robot.t - t0 > p.timeout_s:
            return Outcome(False, "joints", "did not reach the goal in time", {"error_rad": e.tolist()})
        dq = p.gain * e
        scale = np.abs(dq).max() / p.speed
        state = yield Action(dq=dq / scale if scale > 1.0 else dq)
    return Outcome(True, "joints", "", {"error_rad": (goal - state.robot.arm.q).tolist()})


@dataclass(frozen=True)
class HandParams:
    inner: tuple = param((0.7, 0.7, 0.7), 0.0, 2.4, "inner-link goals F1, F2, F3 [rad]", size=3)
    spread: float = param(1.047, 0.0, 3.1416, "spread goal [rad]")
    speed: float = param(1.0, 0.05, 2.5, "finger speed [rad/s]")
    torque: float = param(1.2, 0.1, 1.8, "finger torque limit [N m]")
    timeout_s: float = param(5.0, 0.1, 60.0, "give up after [s]")


def hand(ctx: Context, raw: dict) -> Prim:
    p = parse(HandParams, raw)
    state = yield Action()
    cmd = finger_cmd(p.inner, p.spread, p.speed, p.torque)
    t0 = state.robot.t
    state = yield Action(xdot=np.zeros(6), hand=cmd)
    while state.robot.t - t0 < 0.05 or not (all_settled(state) and all_settled(state, range(3, 4))):
        if state.robot.t - t0 > p.timeout_s:
            return Outcome(False, "hand", "fingers did not settle in time",
                           {"inner": state.robot.hand.inner.tolist()})
        state = yield Action(xdot=np.zeros(6))
    h = state.robot.hand
    metrics = {"inner": h.inner.tolist(), "spread": h.spread, "status": [s.name.lower() for s in h.status]}
    short = [f"F{i + 1}" for i in range(3) if abs(h.inner[i] - p.inner[i]) > 0.05]
    if short:  # stalled before its goal: jammed, or blocked by something
        return Outcome(False, "hand", f"{', '.join(short)} stopped short of the goal "
                       f"({', '.join(f'{h.inner[i]:.2f}' for i in range(3))} rad)", metrics)
    return Outcome(True, "hand", "", metrics)
