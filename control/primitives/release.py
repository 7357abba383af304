"""Compliant release (paper section 4.3).

Servo the hand down until the wrist force shows contact with the surface
(threshold), then open the fingers along waypoints while the hand follows the
force compliantly with F_d = F(t) - F_r, F_r recorded at first contact; then
back away.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from control.engine import Action, Context, Outcome
from control.params import param, parse
from control.primitives.common import ForceFilter, Prim, SensorFault, finger_cmd, move_to_pose
from control.primitives.landing import _surface_normal
from hal.hand import FingerStatus


@dataclass(frozen=True)
class ReleaseParams:
    descend_speed: float = param(0.03, 0.002, 0.1, "approach speed toward the surface [m/s]")
    contact_force: float = param(1.5, 0.2, 20.0, "wrist force change that means contact [N]")
    max_descent: float = param(0.3, 0.01, 0.6, "give up after this descent [m]")
    k_fp: float = param(0.010, 0.0, 0.1, "K_fp while opening [m/s/N]")
    deadband: float = param(0.3, 0.0, 5.0, "deadband on F_d [N]")
    open_inner: float = param(0.6, 0.0, 2.0, "inner angle to open to [rad]")
    waypoints: float = param(5, 1, 50, "opening waypoints")
    finger_speed: float = param(0.6, 0.05, 2.5, "opening speed [rad/s]")
    retreat: float = param(0.10, 0.0, 0.4, "back away this far after opening [m]")


def release(ctx: Context, raw: dict) -> Prim:
    p = parse(ReleaseParams, raw)
    state = yield Action()
    return (yield from releasing(ctx, p, state))


def releasing(ctx: Context, p: ReleaseParams, state) -> Prim:  # noqa: ANN001
    robot = ctx.robot
    n = _surface_normal(ctx)
    ff = ForceFilter(ctx.dt)
    for _ in range(15):
        f = ff.update(state, robot.ft_rotation())
        state = yield Action(xdot=np.zeros(6))
    f_ref = f.copy()
    start = robot.palm_pose().pos.copy()
    impact = 0.0
    while True:  # servo down until the wrist feels the surface
        try:
            fw = ff.update(state, robot.ft_rotation())
        except SensorFault as exc:
            return Outcome(False, "release", f"sensor fault: {exc}", {})
        df = float(np.linalg.norm(fw - f_ref))
        if df > p.contact_force:
            J = robot.jacobian()
            impact = float(abs(np.dot((J @ state.robot.arm.dq)[:3], n)))
            break
        if float(np.dot(start - robot.palm_pose().pos, n)) > p.max_descent:
            return Outcome(False, "release", f"no contact with the surface within {p.max_descent:g} m", {})
        ctx.record(t=state.robot.t, stage="release", f_n=df)
        state = yield Action(xdot=np.concatenate([-n * p.descend_speed, np.zeros(3)]))
    f_r = fw.copy()  # F_r at first contact
    hand = state.robot.hand
    spread = hand.spread
    start_inner = hand.inner.copy()
    n_wp = int(p.waypoints)
    wps = [start_inner + (p.open_inner - start_inner) * (k + 1) / n_wp for k in range(n_wp)]
    wp = 0
    cmd = finger_cmd(wps[0], spread, p.finger_speed, 1.0)
    t0 = state.robot.t
    while True:
        fw = ff.update(state, robot.ft_rotation())
        zp = robot.palm_pose().rot[:, 2]
        f_d = float(np.dot(fw - f_r, zp))
        if abs(f_d) < p.deadband:
            f_d = 0.0
        v_n = float(np.clip(-p.k_fp * f_d, -0.03, 0.03))
        h = state.robot.hand
        if all(s in (FingerStatus.REACHED, FingerStatus.STALLED) for s in h.status[:3]):
            wp += 1
            if wp >= n_wp:
                break
            cmd = finger_cmd(wps[wp], spread, p.finger_speed, 1.0)
        if state.robot.t - t0 > 10.0:
            break
        ctx.record(t=state.robot.t, stage="release", f_n=f_d, v_n=v_n, inner=h.inner)
        state = yield Action(xdot=np.concatenate([v_n * zp, np.zeros(3)]), hand=cmd)
        cmd = None
    placed = robot.palm_pose().pos.copy()
    dest = ctx.memory.get("destination")
    metrics = {"impact_speed_mps": impact}
    if dest is not None:
        metrics["placement_error_m"] = float(np.linalg.norm((placed - dest) - np.dot(placed - dest, n) * n))
    if p.retreat > 0:
        pose = robot.palm_pose()
        yield from move_to_pose(ctx, pose.pos + n * p.retreat, pose.rot, speed=0.08, first=state)
    return Outcome(True, "release", "", metrics)
