"""Compliant finger landing (paper section 4.1, Algorithm 1, Eq. 3).

From the hover pose the hand moves along the palm normal, compliant to the
wrist force (v = K_fp F_d, F_d = F(t) - F_r - F_t through a deadband); as the
strain gauges flag fingers in contact, the hand turns at a constant angular
speed about an axis through the touching fingertip(s) (CP100/CP010/CP001 with
an axis parallel to the surface through that fingertip; CP110/CP101/CP011
with the axis through both fingertips) until all three fingers touch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grasp_hal.control import _fast
from grasp_hal.control.goals import Action, Context, Outcome, Prim
from grasp_hal.control.params import param, parse
from grasp_hal.control.primitives.sensing import ForceFilter, SensorFault, StrainWatch, states_in

CP_NAMES = {(): "none", (0,): "CP100", (1,): "CP010", (2,): "CP001",
            (0, 1): "CP110", (0, 2): "CP101", (1, 2): "CP011", (0, 1, 2): "CP111"}


@dataclass(frozen=True)
class LandParams:
    k_fp: float = param(0.008, 0.0, 0.1, "K_fp: hand speed per newton of F_d [m/s/N]")
    f_attract: float = param(2.0, 0.0, 15.0, "F_t: attractive force that draws the hand down [N]")
    deadband: float = param(0.3, 0.0, 5.0, "deadband on F_d [N]")
    omega: float = param(0.15, 0.0, 1.0, "angular speed about the control axis [rad/s]")
    max_speed: float = param(0.04, 0.001, 0.1, "cap on the linear speed [m/s]")
    strain_threshold: float = param(50.0, 5.0, 1000.0, "contact threshold: strain change [counts]")
    strain_limit: float = param(800.0, 50.0, 2000.0, "abort above this strain change [counts]")
    force_limit: float = param(30.0, 1.0, 80.0, "abort above this tared wrist force [N]")
    max_travel: float = param(0.15, 0.01, 0.5, "give up after this travel along the normal [m]")
    max_tilt_deg: float = param(35.0, 1.0, 60.0, "give up when the palm turns this far from the surface")
    timeout_s: float = param(20.0, 0.5, 120.0, "give up after this long [s]")
    settle_s: float = param(0.3, 0.0, 5.0, "hold with all fingers down before finishing [s]")


def land(ctx: Context, raw: dict) -> Prim:
    p = parse(LandParams, raw)
    state = yield Action()
    return (yield from landing(ctx, p, state))


def landing(ctx: Context, p: LandParams, state) -> Prim:  # noqa: ANN001
    robot = ctx.robot
    normal = _surface_normal(ctx)
    ff = ForceFilter(ctx.dt)
    sw = ctx.watch(StrainWatch(p.strain_threshold, p.strain_limit, ctx.dt))
    # Algorithm 1, line 2: reference strains and force, hand still
    samples, n_ref = 0, states_in(ctx.dt, 0.03)
    while True:
        f = ff.update(state, robot.ft_rotation())
        samples += 1
        if sw.record_ref(state, n_ref) and samples >= n_ref:
            break
        state = yield Action(xdot=np.zeros(6))
    f_ref = f.copy()
    ctx.memory.setdefault("f_free", f_ref.copy())
    start = robot.palm_pose().pos.copy()
    t0 = state.robot.t
    max_force = 0.0
    touch_order: list[int] = []
    while True:
        try:
            fw = ff.update(state, robot.ft_rotation())
            sw.update(state)
        except SensorFault as exc:
            return Outcome(False, "land", f"sensor fault: {exc}", _metrics(sw, max_force, touch_order))
        pose = robot.palm_pose()
        zp = pose.rot[:, 2]
        f_n = float(np.dot(fw - f_ref, zp))  # pushing the hand into the surface: > 0
        max_force = max(max_force, float(_fast.norm(fw - f_ref)))
        contacts = tuple(int(i) for i in np.flatnonzero(sw.contact))
        for i in contacts:
            if i not in touch_order:
                touch_order.append(i)
        tips = robot.fingertips()
        ctx.record(t=state.robot.t, stage="land", strain=np.abs(
            np.array(state.robot.strain.raw, float) - sw.ref), contact=sw.contact.astype(int),
            f_n=f_n)
        if len(contacts) == 3:
            break
        if np.max(sw.max_delta) > p.strain_limit:
            return Outcome(False, "land", f"strain above limit ({p.strain_limit:g} counts)",
                           _metrics(sw, max_force, touch_order))
        if max_force > p.force_limit:
            return Outcome(False, "land", f"wrist force above limit ({p.force_limit:g} N)",
                           _metrics(sw, max_force, touch_order))
        travel = float(np.dot(start - pose.pos, normal))
        if travel > p.max_travel:
            return Outcome(False, "land", f"no contact of all fingers within {p.max_travel:g} m of travel",
                           _metrics(sw, max_force, touch_order))
        tilt = np.degrees(np.arccos(_fast.clip(np.dot(-zp, normal), -1, 1)))
        if tilt > p.max_tilt_deg:
            return Outcome(False, "land", f"palm tilted {tilt:.0f} deg from the surface",
                           _metrics(sw, max_force, touch_order))
        if state.robot.t - t0 > p.timeout_s:
            return Outcome(False, "land", f"timeout after {p.timeout_s:g} s", _metrics(sw, max_force, touch_order))
        # Eq. 3 through a deadband: F_d = F - F_r - F_t
        f_d = f_n - p.f_attract
        if abs(f_d) < p.deadband:
            f_d = 0.0
        v_n = float(_fast.clip(-p.k_fp * f_d, -p.max_speed, p.max_speed))  # along +zp = toward the surface
        point, axis = control_point(tips, contacts, normal)
        w = np.zeros(3) if axis is None else p.omega * axis
        v = v_n * zp
        ctx.record(v_n=v_n, w=float(_fast.norm(w)), cp=CP_NAMES[contacts])
        state = yield Action(xdot=np.concatenate([v, w]), point=point)
    # all three down: hold still a moment, compliant
    t1 = state.robot.t
    while state.robot.t - t1 < p.settle_s:
        fw = ff.update(state, robot.ft_rotation())
        sw.update(state)
        zp = robot.palm_pose().rot[:, 2]
        f_d = float(np.dot(fw - f_ref, zp)) - p.f_attract
        v_n = float(_fast.clip(-p.k_fp * (0.0 if abs(f_d) < p.deadband else f_d), -p.max_speed, p.max_speed))
        state = yield Action(xdot=np.concatenate([v_n * zp, np.zeros(3)]))
    ctx.memory["strain_landed"] = np.array(state.robot.strain.raw, float)
    ctx.memory["landed_pose"] = robot.palm_pose()
    # where the surface is along its normal: the fingertips are resting on it now
    ctx.memory["surface_level"] = float(np.mean(robot.fingertips() @ normal))
    m = _metrics(sw, max_force, touch_order)
    m["landing_time_s"] = float(state.robot.t - t0)
    return Outcome(True, "land", "", m)


def control_point(tips: np.ndarray, contacts: tuple[int, ...],
                  normal: np.ndarray) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Control point and unit rotation axis for the contact set (None, None with no contact).

    The axis is signed so that turning positively about it brings the fingers
    not yet in contact toward the surface.
    """
    if len(contacts) == 0 or len(contacts) == 3:
        return None, None
    others = [i for i in range(3) if i not in contacts]
    if len(contacts) == 1:
        cp = tips[contacts[0]]
        d = tips[others].mean(axis=0) - cp
        d -= np.dot(d, normal) * normal
        axis = np.cross(normal, d)
    else:
        cp = tips[list(contacts)].mean(axis=0)
        axis = tips[contacts[1]] - tips[contacts[0]]
        axis -= np.dot(axis, normal) * normal
        d = tips[others[0]] - cp
    if _fast.norm(axis) < 1e-9:
        return cp, None
    axis = axis / _fast.norm(axis)
    # the free fingertip's velocity (axis x d) must point into the surface
    if np.dot(np.cross(axis, d), normal) > 0:
        axis = -axis
    return cp, axis


def _surface_normal(ctx: Context) -> np.ndarray:
    if ctx.perception is not None:
        return np.asarray(ctx.perception["surface_normal"], float)
    return -ctx.robot.palm_pose().rot[:, 2]  # no perception: the palm's own normal


def _metrics(sw: StrainWatch, max_force: float, order: list[int]) -> dict:
    return {"max_strain_delta": sw.max_delta.tolist(), "max_wrist_force_n": max_force,
            "touch_order": [f"F{i + 1}" for i in order]}
