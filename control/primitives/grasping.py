"""Compliant grasping (paper section 4.2, Algorithm 2, Eq. 4).

Two loops run together: the hand moves along the palm normal compliant to the
wrist force (v = K_fp F_d, F_d = F(t) - F_r - F_t, F_r recorded at the start),
keeping the fingertips on the surface, while the fingers close along
waypoints; the next waypoints go out only when every finger has reached its
current one (synchronisation). *pinch* stops each finger at object contact
(strain change, stall or breakaway); *envelop* then pushes the hand down with
extra finger torque so the object slips toward the palm, and closes fully.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grasp_hal.control import _fast
from grasp_hal.control.goals import Action, Context, Outcome, Prim
from grasp_hal.control.params import param, parse
from grasp_hal.control.primitives.fingers import finger_cmd
from grasp_hal.control.primitives.palm_motion import station_keep
from grasp_hal.control.primitives.sensing import ForceFilter, SensorFault, StrainWatch, states_in
from grasp_hal.control.primitives.strain_governor import StrainGovernor, governed, halted
from grasp_hal.hal.hand import FingerStatus
from grasp_hal.hal.strain import STRAIN_LIMIT


@dataclass(frozen=True)
class GraspParams:
    mode: str = param("pinch", choices=("pinch", "envelop"), doc="pinch (fingertips) or envelop")
    k_fp: float = param(0.010, 0.0, 0.1, "K_fp [m/s/N]")
    f_attract: float = param(2.0, -10.0, 15.0, "F_t during closing [N]")
    deadband: float = param(0.3, 0.0, 5.0, "deadband on F_d [N]")
    max_speed: float = param(0.04, 0.001, 0.1, "cap on the hand speed [m/s]")
    final_inner: float = param(2.0, 0.5, 2.4, "last waypoint of the inner links [rad]")
    waypoints: float = param(10, 1, 50, "number of waypoints from the pre-shape to final_inner")
    finger_speed: float = param(0.4, 0.05, 2.5, "finger speed between waypoints [rad/s]")
    finger_torque: float = param(1.3, 0.1, 1.8, "finger torque limit while closing [N m]")
    push_on_contact: bool = param(True, doc="a finger that touched the object keeps closing with push_torque until all three are blocked, centring the object instead of propping the hand up; False: stop it at contact (the paper's pinch)")
    push_torque: float = param(0.8, 0.1, 1.8, "finger torque limit once the finger is on the object [N m]")
    stall_s: float = param(0.25, 0.05, 2.0, "a finger short of its goal that has not moved progress_rad for this long is blocked [s]")
    progress_rad: float = param(0.01, 0.001, 0.2, "progress that resets the blocked-finger watchdog [rad]")
    contact_strain: float = param(180.0, 20.0, 1500.0, "object contact: strain change from the landed reference [counts]")
    envelop_push: float = param(5.0, 0.0, 20.0, "F_t while enveloping [N]")
    envelop_speed: float = param(1.0, 0.05, 2.5, "finger speed of the envelop's close [rad/s]: a blocked finger pushes with the torque its servo's lead (20 N m/rad) builds in the 0.1 s before it stalls, 0.8 N m at 0.4 rad/s, under the 1.2 N m breakaway; at 1.0 rad/s the distal links break away and curl over a flat edge")
    envelop_torque: float = param(1.8, 0.1, 1.8, "finger torque while enveloping [N m]")
    envelop_pair_scale: float = param(1.0, 0.2, 1.0, "F1's and F2's envelop torque relative to F3's (with pair_torque_scale on top where it applies); 1/(2 cos spread) balances the pair's push along F3's axis against F3's")
    strain_limit: float = param(STRAIN_LIMIT, 50.0, 2000.0, "abort above this strain change [counts]")
    strain_soft: float = param(1200.0, 0.0, 2000.0, "strain governor (strain_governor.StrainGovernor): above this strain change on any finger every finger's torque limit is lowered, from the grasp through the transport, so a squeeze ends under strain_limit instead of at it [counts]; 0 = off")
    governor_rate: float = param(40.0, 0.5, 250.0, "above strain_soft the torque limits fall as exp(-governor_rate t) (8 % per 2 ms tick), fast enough for a squeeze on the 57 mm fingertip's lever to end under strain_limit; below strain_soft - 100 they come back by governor_rate / 4 per second [1/s]")
    governor_floor: float = param(0.3, 0.05, 1.0, "the governor lowers the torque limits to no less than this fraction")
    force_limit: float = param(40.0, 1.0, 80.0, "abort above this tared wrist force [N]")
    timeout_s: float = param(25.0, 0.5, 120.0, "give up after this long [s]")
    closed_tol: float = param(0.03, 0.0, 0.5, "fail when F3 and F1 or F2 end within this of final_inner [rad] (they closed all the way, holding nothing) while the third is jam_gap short (a jammed finger); 0 = no check")
    jam_gap: float = param(0.5, 0.05, 2.0, "see closed_tol [rad]")
    k_hold: float = param(2.0, 0.0, 20.0, "hold the palm's position across its normal and its orientation at this gain [1/s] (0 = pure velocity: the arm may creep)")
    pair_torque_scale: float = param(0.6, 0.2, 1.0, "F1's and F2's torque limits relative to F3's when the launch closed the cup's spread (LaunchParams.avoid_protrusions: F1 and F2 side by side against F3 alone), so the pair's summed push does not drive F3's fingertip past its strain range; 1 = the same limits")
    feedforward: bool = param(True, doc="add the fingertips' own approach rate to the hand velocity, so the tips stay on the surface as the fingers curl (an addition to the paper)")


def grasp(ctx: Context, raw: dict) -> Prim:
    p = parse(GraspParams, raw)
    state = yield Action()
    return (yield from governed(grasping(ctx, p, state), governor(p), "grasp"))


def governor(p: GraspParams, ref: np.ndarray | None = None) -> StrainGovernor:
    """The strain governor of a grasp and of the lift and transport that hold it;
    `ref`: the gauges in free air (else the grasp's first readings)."""
    return StrainGovernor(p.strain_soft, p.strain_limit, p.governor_rate, p.governor_floor, ref=ref)


def grasping(ctx: Context, p: GraspParams, state) -> Prim:  # noqa: ANN001
    robot = ctx.robot
    ff = ForceFilter(ctx.dt)
    sw = ctx.watch(StrainWatch(p.contact_strain, p.strain_limit, ctx.dt))
    n_ref = states_in(ctx.dt, 0.02)
    for _ in range(n_ref):  # Algorithm 2, line 2: F_r
        f = ff.update(state, robot.ft_rotation())
        sw.record_ref(state, n_ref)
        state = yield Action(xdot=np.zeros(6))
    f_ref = f.copy()
    hand = state.robot.hand
    start = hand.inner.copy()
    spread = hand.spread
    n_wp = int(p.waypoints)
    targets = [start + (p.final_inner - start) * (k + 1) / n_wp for k in range(n_wp)]
    wp = 0
    stopped = np.zeros(3, dtype=bool)
    goal = targets[0].copy()
    pair = np.array([p.pair_torque_scale, p.pair_torque_scale, 1.0]) if ctx.memory.get("station_cleared") \
        else np.ones(3)
    cmd = finger_cmd(goal, spread, p.finger_speed, pair * p.finger_torque)
    t0 = state.robot.t
    max_force = 0.0
    phase = "close"
    f_t = p.f_attract
    t_phase = t0
    depth_prev = _tip_depth(robot)
    pos0, rot0 = robot.palm_pose().pos.copy(), robot.palm_pose().rot.copy()
    prog_q = state.robot.hand.inner.copy()  # progress watchdog: inner angle and time of last progress
    prog_t = np.full(3, state.robot.t)
    while True:
        try:
            fw = ff.update(state, robot.ft_rotation())
            d = sw.update(state)
        except SensorFault as exc:
            return Outcome(False, "grasp", f"sensor fault: {exc}", _m(sw, max_force, state))
        h = state.robot.hand
        zp = robot.palm_pose().rot[:, 2]
        f_n = float(np.dot(fw - f_ref, zp))
        max_force = max(max_force, float(_fast.norm(fw - f_ref)))
        if np.max(sw.max_delta) > p.strain_limit:
            return (yield from halted(state, Outcome(
                False, "grasp", f"strain above limit ({p.strain_limit:g} counts)", _m(sw, max_force, state))))
        if max_force > p.force_limit:
            return (yield from halted(state, Outcome(
                False, "grasp", f"wrist force above limit ({p.force_limit:g} N)", _m(sw, max_force, state))))
        if state.robot.t - t0 > p.timeout_s:
            return Outcome(False, "grasp", f"timeout after {p.timeout_s:g} s", _m(sw, max_force, state))
        moved = np.abs(h.inner - prog_q) > p.progress_rad
        prog_q = np.where(moved, h.inner, prog_q)
        prog_t = np.where(moved, state.robot.t, prog_t)
        # a finger is blocked when the hand says STALLED or when it has made no progress
        # for stall_s while short of its goal (the hand only flags stalls far from the goal)
        stuck = [h.status[i] == FingerStatus.STALLED or
                 (state.robot.t - prog_t[i] > p.stall_s and abs(h.inner[i] - goal[i]) > 0.02) for i in range(3)]
        if phase == "close":
            for i in range(3):
                if not stopped[i] and (sw.contact[i] or stuck[i] or h.breakaway[i]):
                    stopped[i] = True  # this finger is on the object
                    if not p.push_on_contact:  # from the motor: after a breakaway it is past
                        # the inner angle, and a goal from the inner angle would open the distal link
                        goal[i] = h.motor_position()[i] + (0.15 if p.mode == "pinch" else 0.0)
                    cmd = finger_cmd(goal, spread, p.finger_speed, pair * _torques(p, stopped))
            blocked = all(stuck)
            if stopped.all() and (not p.push_on_contact or blocked):
                if p.mode == "pinch":
                    phase = "squeeze"
                else:
                    phase = "envelop"
                    f_t = p.envelop_push
                    goal = np.full(3, p.final_inner + 0.3)
                    cmd = finger_cmd(np.minimum(goal, 2.4), spread, p.envelop_speed, _envelop_torques(p, pair))
                t_phase = state.robot.t
            else:
                moving = [i for i in range(3) if p.push_on_contact or not stopped[i]]
                if all(h.status[i] == FingerStatus.REACHED or stuck[i] for i in moving) and \
                        all(abs(h.inner[i] - goal[i]) < 0.05 or stuck[i] for i in moving):
                    wp += 1  # Algorithm 2, line 8-9: every finger reached its waypoint
                    if wp >= n_wp:
                        # all on the object, not all blocked: good enough; so is F3 against one of
                        # F1/F2 (the other closed past the object's end, e.g. beside a hammer's head)
                        if stopped.all() or (stopped[2] and (stopped[0] or stopped[1])):
                            phase = "squeeze" if p.mode == "pinch" else phase
                            if p.mode != "pinch":
                                phase = "envelop"
                                f_t = p.envelop_push
                                goal = np.full(3, p.final_inner + 0.3)
                                cmd = finger_cmd(np.minimum(goal, 2.4), spread, p.envelop_speed, _envelop_torques(p, pair))
                            t_phase = state.robot.t
                        else:
                            return Outcome(False, "grasp", "fingers closed without touching the object (missed it)",
                                           _m(sw, max_force, state))
                    else:
                        for i in moving:
                            goal[i] = targets[wp][i]
                        cmd = finger_cmd(goal, spread, p.finger_speed, pair * _torques(p, stopped))
        elif phase in ("squeeze", "envelop"):
            settled = all(s in (FingerStatus.REACHED, FingerStatus.STALLED) for s in h.status[:3])
            if state.robot.t - t_phase > 0.4 and (settled or state.robot.t - t_phase > 3.0):
                break
        f_d = f_n - f_t
        if abs(f_d) < p.deadband:
            f_d = 0.0
        v_n = float(_fast.clip(-p.k_fp * f_d, -p.max_speed, p.max_speed))
        depth = _tip_depth(robot)
        if p.feedforward and phase == "close":
            v_n += float(_fast.clip((depth_prev - depth) / ctx.dt, -0.1, 0.1))
        depth_prev = depth
        ctx.record(t=state.robot.t, stage="grasp", strain=d, inner=h.inner, outer=h.outer,
                   status=[int(s) for s in h.status[:3]], v_n=v_n, f_n=f_n, waypoint=wp)
        hold = station_keep(robot, pos0, rot0, zp, p.k_hold, p.k_hold) if p.k_hold > 0 else np.zeros(6)
        state = yield Action(xdot=np.concatenate([v_n * zp, np.zeros(3)]) + hold, hand=cmd)
        cmd = None
    inner = state.robot.hand.inner
    closed = inner >= p.final_inner - p.closed_tol  # closed all the way: nothing stopped it
    lagging = [i for i in (0, 1) if inner[i] < p.final_inner - p.jam_gap]
    if p.closed_tol > 0 and closed[2] and (closed[0] or closed[1]) and lagging:
        # F3 and a finger opposite it closed all the way (nothing between them), while the
        # other stopped far short: it is jammed, not on an object (an object wrapped by all
        # three, pushed up into the palm, ends with all three closed: that is a grasp)
        i = lagging[0]
        return Outcome(False, "grasp", f"fingers closed on nothing: F3 and F{2 - i} closed fully, "
                       f"F{i + 1} stopped at {inner[i]:.2f} rad (jammed?)", _m(sw, max_force, state))
    # the motors' positions, the base of the hold's goals (after a breakaway, past the inner angle)
    ctx.memory["grasp_motor"] = state.robot.hand.motor_position()
    # the fingers that closed all the way to their last goal, blocked by nothing: the
    # hold does not drive them on (transport.squeeze)
    ctx.memory["grasp_closed"] = inner >= np.minimum(goal, 2.4) - max(p.closed_tol, 0.03)
    ctx.memory["grasp_palm_pos"] = robot.palm_pose().pos.copy()  # the object still on the surface
    return Outcome(True, "grasp", "", _m(sw, max_force, state))



def _envelop_torques(p: GraspParams, pair: np.ndarray) -> np.ndarray:
    """The envelop's torque limits: F1's and F2's also times envelop_pair_scale."""
    return pair * p.envelop_torque * np.array([p.envelop_pair_scale, p.envelop_pair_scale, 1.0])


def _torques(p: GraspParams, stopped: np.ndarray) -> np.ndarray:
    return np.where(stopped, p.push_torque, p.finger_torque)


def _tip_depth(robot) -> float:  # noqa: ANN001
    """Mean depth of the fingertips below the palm, along the palm normal [m]."""
    pose = robot.palm_pose()
    return float(np.mean((robot.fingertips() - pose.pos) @ pose.rot[:, 2]))


def _m(sw: StrainWatch, max_force: float, state) -> dict:  # noqa: ANN001
    return {"max_strain_delta": sw.max_delta.tolist(), "max_wrist_force_n": max_force,
            "final_inner": state.robot.hand.inner.tolist()}
