"""Compliant release (paper section 4.3).

Servo the hand down until the wrist force shows contact with the surface
(threshold), then open the fingers along waypoints while the hand follows the
force compliantly with F_d = F(t) - F_r, F_r recorded at first contact; then
back away along the surface normal.

Contact detection: the wrist force is low-passed, its reference is taken with
the hand at rest (after the transport's motion has died out), the descent
speed ramps up and down smoothly (so the payload's inertia does not look like
a contact), and contact is the *unloading* of the wrist along the surface
normal (the table taking the object's weight or pushing the fingers up), not
any change of the force vector. When the grasp height is known (the palm's
height above the surface when the object still lay on it, remembered by the
grasp), the hand comes down fast to a little above it and slowly from there,
so the object touches down gently.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grasp_hal.control import _fast
from grasp_hal.control.goals import Action, Context, Outcome, Prim
from grasp_hal.control.params import param, parse
from grasp_hal.control.primitives.fingers import finger_cmd
from grasp_hal.control.primitives.grasping import _tip_depth
from grasp_hal.control.primitives.landing import _surface_normal
from grasp_hal.control.primitives.palm_motion import move_to_pose, station_keep
from grasp_hal.control.primitives.sensing import ForceFilter, SensorFault
from grasp_hal.hal.hand import FingerStatus


@dataclass(frozen=True)
class ReleaseParams:
    descend_speed: float = param(0.08, 0.002, 0.1, "approach speed toward the surface, far from it [m/s]")
    touch_speed: float = param(0.02, 0.001, 0.05, "approach speed near the expected contact [m/s]")
    slow_margin: float = param(0.03, 0.0, 0.3, "go slow from this far above the expected contact [m]")
    accel: float = param(0.20, 0.005, 1.0, "ramp of the descent speed [m/s^2]")
    settle_s: float = param(0.4, 0.0, 3.0, "hold still before taking the reference force [s]")
    filter_hz: float = param(8.0, 0.5, 50.0, "low-pass of the wrist force while looking for contact [Hz]")
    min_payload_fraction: float = param(0.5, 0.0, 1.0, "fail unless the wrist feels this fraction of the expected weight before the release (the object was lost on the way; not checked under 0.5 N)")
    contact_force: float = param(0.3, 0.2, 20.0, "wrist unloading along the normal that means contact [N]")
    far_contact_force: float = param(2.0, 0.0, 20.0, "added to contact_force above the slow zone, where the hand moves fast [N]")
    far_contact_fraction: float = param(0.3, 0.0, 1.0, "and this fraction of the payload [N/N]")
    max_descent: float = param(0.3, 0.01, 0.6, "give up after this descent [m]")
    descend_timeout_s: float = param(30.0, 1.0, 300.0, "give up when nothing touched this long after the descent began [s]: twice the default max_descent at the default touch_speed (0.3 m at 0.02 m/s is 15 s); a hand held up by something the wrist does not feel would otherwise press on forever")
    place_speed: float = param(0.01, 0.0, 0.05, "after first contact, keep lowering at this speed [m/s]")
    place_depth: float = param(0.003, -0.03, 0.03, "lower the palm to this far below its grasp height at most [m]")
    support_fraction: float = param(0.7, 0.0, 2.0, "placed once the wrist unloads by this fraction of the payload (+ contact_force)")
    max_press: float = param(6.0, 0.5, 30.0, "placed at the latest when the surface pushes this hard [N]")
    place_timeout_s: float = param(4.0, 0.1, 20.0, "placed at the latest this long after first contact [s]")
    to_grasp_height: bool = param(True, doc="after first contact, lower until the palm is back at its grasp height (the object then lies as it lay); False = until the surface carries support_fraction of the payload")
    stall_s: float = param(0.5, 0.05, 5.0, "placed when the palm has not gone 1 mm lower for this long after first contact [s]")
    ref_after_placing: bool = param(True, doc="F_r for the compliant opening: the force once placed (True) or at first contact (False, the paper)")
    press_s: float = param(0.3, 0.0, 3.0, "after contact, let the object settle before opening [s]")
    k_fp: float = param(0.01, 0.0, 0.1, "K_fp while opening [m/s/N]")
    deadband: float = param(0.3, 0.0, 5.0, "deadband on F_d [N]")
    max_speed: float = param(0.03, 0.001, 0.1, "cap on the compliant hand speed while opening [m/s]")
    open_inner: float = param(0.7, 0.0, 2.0, "inner angle to open to [rad]")
    waypoints: float = param(6, 1, 50, "opening waypoints")
    finger_speed: float = param(0.15, 0.05, 2.5, "opening speed while the fingers hand the object over to the surface (the first hand_over) [rad/s]: a fast opening shoves a heavy round object out of the fingers and it rolls")
    hand_over: float = param(0.8, 0.0, 3.0, "open this far at finger_speed, the rest at after_speed [rad]")
    after_speed: float = param(0.8, 0.05, 2.5, "opening speed once the object is handed over [rad/s]")
    finger_torque: float = param(1.0, 0.1, 1.8, "finger torque limit while opening [N m]")
    k_hold: float = param(4.0, 0.0, 20.0, "hold the palm's position across the normal and its orientation at this gain [1/s] (0 = pure velocity, the arm may creep)")
    feedforward: bool = param(False, doc="raise the hand at the rate the opening fingertips reach down (the counterpart of the grasp's feedforward; an addition to the paper), so they do not dig into the surface and shove the hand and the object")
    tip_floor: bool = param(True, doc="while opening, raise the hand only when the lowest fingertip would go below the surface found by the landing, so the tips slide out along it instead of digging in (an addition to the paper). Unlike `feedforward`, it does not lift a light object still between the fingers")
    tip_clearance: float = param(0.002, -0.01, 0.03, "keep the lowest fingertip this far above the surface level [m]")
    k_floor: float = param(5.0, 0.0, 50.0, "gain of the tip floor [1/s]")
    floor_speed: float = param(0.04, 0.0, 0.1, "cap on the tip floor's hand speed [m/s]")
    retreat: float = param(0.06, 0.0, 0.4, "back away this far after opening [m]")
    retreat_speed: float = param(0.10, 0.005, 0.3, "retreat speed [m/s]")


def release(ctx: Context, raw: dict) -> Prim:
    p = parse(ReleaseParams, raw)
    state = yield Action()
    return (yield from releasing(ctx, p, state))


def releasing(ctx: Context, p: ReleaseParams, state) -> Prim:  # noqa: ANN001
    robot = ctx.robot
    n = _surface_normal(ctx)
    ff = ForceFilter(ctx.dt, cutoff_hz=p.filter_hz)
    t_hold = state.robot.t
    acc = []
    support = ctx.memory.get("support")  # the held payload's weight, carried by the lift/transport
    while state.robot.t - t_hold < p.settle_s or len(acc) < 25:  # at rest, then average the reference
        f = ff.update(state, robot.ft_rotation())
        if state.robot.t - t_hold >= p.settle_s * 0.5:
            acc.append(f.copy())
        load = support.update(state, robot.ft_rotation()) if support is not None else None
        state = yield Action(xdot=np.zeros(6), load=load)
    f_ref = np.mean(acc, axis=0)
    if support is not None:
        support.frozen = True  # from here a constant: the surface taking the weight must not feed back
    start = robot.palm_pose().pos.copy()
    rot0 = robot.palm_pose().rot.copy()
    # how far down the surface is expected: the palm's height over it at grasp time
    slow_after = None
    grasp_pos = ctx.memory.get("grasp_palm_pos")
    if grasp_pos is not None and ctx.perception is not None:
        sp = np.asarray(ctx.perception["surface_point"], float)
        h_grasp = float(np.dot(grasp_pos - sp, n))
        h_now = float(np.dot(start - sp, n))
        slow_after = max(0.0, h_now - h_grasp - p.slow_margin)
    f_free = ctx.memory.get("f_free")
    payload = max(0.0, float(np.dot(f_ref - f_free, n))) if f_free is not None else 0.0
    mass = (ctx.perception or {}).get("mass")
    # the weight to expect: the perceived mass's, or with none perceived what the wrist
    # measured at the lift
    expected = float(mass) * 9.81 if mass is not None else ctx.memory.get("lift_payload_n")
    if f_free is not None and expected is not None and float(expected) >= 0.5 \
            and payload < p.min_payload_fraction * float(expected):
        said = "expected" if mass is not None else "measured at the lift"
        return Outcome(False, "release", f"object lost before the release: wrist feels {payload:.2f} N of "
                       f"{float(expected):.2f} N {said}", {})
    impact = 0.0
    speed = 0.0
    touched = False
    f_r = None
    while True:  # servo down until the wrist feels the surface, then set the object down
        try:
            fw = ff.update(state, robot.ft_rotation())
        except SensorFault as exc:
            return Outcome(False, "release", f"sensor fault: {exc}", {})
        unload = float(np.dot(f_ref - fw, n))  # the surface pushing the hand/object up
        descent = float(np.dot(start - robot.palm_pose().pos, n))
        # far above the expected contact (fast, with the payload's inertia in the reading)
        # only a clear unloading is a contact; near it, the sensitive threshold
        far = slow_after is not None and descent < slow_after
        threshold = p.contact_force + (p.far_contact_force + p.far_contact_fraction * payload if far else 0.0)
        if not touched and unload > threshold:
            touched = True  # first contact (paper: F_r here)
            J = robot.jacobian()
            impact = float(abs(np.dot((J @ state.robot.arm.dq)[:3], n)))
            t_touch = state.robot.t
            f_r = fw.copy()
            stall_d, stall_t = descent, t_touch
        if touched:
            # keep lowering slowly until the palm is back at its grasp height, so the object
            # lies as it lay (an object held tilted touches with one end first and pivots
            # down flat), or, with no grasp height known, until the surface carries it
            at_grasp = slow_after is not None and descent >= slow_after + p.slow_margin + p.place_depth
            carried = unload > p.support_fraction * payload + p.contact_force
            if descent > stall_d + 0.001:
                stall_d, stall_t = descent, state.robot.t
            stalled = state.robot.t - stall_t > p.stall_s  # something under the hand stops it
            placed_by = (("grasp height" if at_grasp else None) if slow_after is not None and p.to_grasp_height
                         else ("carried" if carried else None)) \
                or ("max press" if unload > p.max_press else None) or ("stalled" if stalled else None) \
                or ("timeout" if state.robot.t - t_touch > p.place_timeout_s else None)
            if placed_by is not None:  # what ended the placing, for the metrics
                break
        if descent > p.max_descent:
            return Outcome(False, "release", f"no contact with the surface within {p.max_descent:g} m", {})
        if not touched and state.robot.t - t_hold > p.descend_timeout_s:
            return Outcome(False, "release", f"no contact with the surface within {p.descend_timeout_s:g} s "
                           f"(the palm went {descent:.3f} m down)", {})
        if touched:
            target = p.place_speed
        elif slow_after is None:
            target = p.touch_speed if descent > 0.02 else p.descend_speed
        elif descent < slow_after:
            # brake in time to be at touch speed when the slow zone begins
            target = min(p.descend_speed, float(np.sqrt(p.touch_speed ** 2 + 2 * p.accel * (slow_after - descent))))
        else:
            target = p.touch_speed
        speed = min(target, speed + p.accel * ctx.dt) if speed < target else max(target, speed - p.accel * ctx.dt)
        ctx.record(t=state.robot.t, stage="release", f_n=unload, v=speed)
        hold = station_keep(robot, start, rot0, n, p.k_hold, p.k_hold) if p.k_hold > 0 else np.zeros(6)
        load = support.load if support is not None else None
        state = yield Action(xdot=np.concatenate([-n * speed, np.zeros(3)]) + hold, load=load)
    t1 = state.robot.t
    phases = {"descend_s": t_touch - t_hold, "place_s": t1 - t_touch}
    while state.robot.t - t1 < p.press_s:  # stop and let the object settle on the surface
        fw = ff.update(state, robot.ft_rotation())
        hold = station_keep(robot, start, rot0, n, p.k_hold, p.k_hold) if p.k_hold > 0 else np.zeros(6)
        # the surface has the object: hand its weight over from the arm's support
        fade = max(0.0, 1.0 - (state.robot.t - t1) / max(p.press_s, 1e-6))
        state = yield Action(xdot=hold, load=support.load * fade if support is not None else None)
    f_r = fw.copy() if p.ref_after_placing else f_r
    hand = state.robot.hand
    spread = hand.spread
    # from the motors (past the inner angle of a finger that broke away): the first
    # waypoints then open such a finger's distal link gradually, like the others
    start_inner = hand.motor_position()
    n_wp = int(p.waypoints)
    wps = [start_inner + (p.open_inner - start_inner) * (k + 1) / n_wp for k in range(n_wp)]
    wp = 0

    def opening(k: int):  # noqa: ANN202
        speed = p.finger_speed if float(np.max(start_inner - wps[k])) <= p.hand_over + 1e-9 else p.after_speed
        return finger_cmd(np.maximum(wps[k], 0.0), spread, speed, p.finger_torque)

    cmd = opening(0)
    t0 = state.robot.t
    phases["press_s"] = t0 - t1
    level = ctx.memory.get("surface_level")  # the surface along n, found by the landing
    depth_prev = _tip_depth(robot)
    while True:
        fw = ff.update(state, robot.ft_rotation())
        zp = robot.palm_pose().rot[:, 2]
        f_d = float(np.dot(fw - f_r, zp))
        if abs(f_d) < p.deadband:
            f_d = 0.0
        v_n = float(_fast.clip(-p.k_fp * f_d, -p.max_speed, p.max_speed))
        depth = _tip_depth(robot)
        if p.feedforward:  # the opening tips reach down: take the hand up by as much
            v_n += float(_fast.clip((depth_prev - depth) / ctx.dt, -0.1, 0.0))
        depth_prev = depth
        if p.tip_floor and level is not None:
            # the opening tips reach down: take the hand up so the lowest stays on the surface
            low = float(np.min(robot.fingertips() @ n)) - level - p.tip_clearance
            v_n += float(_fast.clip(p.k_floor * low, -p.floor_speed, 0.0))  # v_n < 0: away from the surface
        h = state.robot.hand
        if all(s in (FingerStatus.REACHED, FingerStatus.STALLED) for s in h.status[:3]):
            wp += 1  # every finger at its waypoint: the next one (synchronised opening)
            if wp >= n_wp:
                break
            cmd = opening(wp)
        if state.robot.t - t0 > 10.0:
            break
        ctx.record(t=state.robot.t, stage="release", f_n=f_d, v_n=v_n, inner=h.inner)
        hold = station_keep(robot, start, rot0, zp, p.k_hold, p.k_hold) if p.k_hold > 0 else np.zeros(6)
        state = yield Action(xdot=np.concatenate([v_n * zp, np.zeros(3)]) + hold, hand=cmd)
        cmd = None
    placed = robot.palm_pose().pos.copy()
    dest = ctx.memory.get("destination")
    phases["open_s"] = state.robot.t - t0
    metrics = {"impact_speed_mps": impact, "phases_s": phases, "placed_by": placed_by}
    if dest is not None:
        metrics["placement_error_m"] = float(_fast.norm((placed - dest) - np.dot(placed - dest, n) * n))
    if p.retreat > 0:
        pose = robot.palm_pose()
        yield from move_to_pose(ctx, pose.pos + n * p.retreat, pose.rot, speed=p.retreat_speed, first=state)
    return Outcome(True, "release", "", metrics)
