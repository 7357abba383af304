"""Lift and transport (paper section 4, step 3): away from the surface along its
normal, then across to the destination at the same height, squeezing."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grasp_hal.control import _fast
from grasp_hal.control.goals import Action, Context, Outcome, Prim
from grasp_hal.control.params import param, parse
from grasp_hal.control.primitives.fingers import finger_cmd, held_where_stalled
from grasp_hal.control.primitives.landing import _surface_normal
from grasp_hal.control.primitives.palm_motion import hold_for, move_to_pose
from grasp_hal.control.primitives.sensing import ForceFilter, PayloadSupport, states_in

G = 9.81


@dataclass(frozen=True)
class LiftParams:
    height: float = param(0.12, 0.01, 0.4, "lift height along the surface normal [m]")
    speed: float = param(0.10, 0.005, 0.3, "lift speed [m/s]")
    hold_torque: float = param(1.5, 0.1, 1.8, "finger torque while holding [N m]")
    squeeze_advance: float = param(0.25, 0.0, 1.0, "finger goals this far past the grasp while holding [rad]")
    min_payload_fraction: float = param(0.7, 0.0, 1.0, "held if the wrist feels this fraction of the expected weight (an object lifted by one end and dragging feels about half); not checked under min_payload_n")
    min_payload_n: float = param(0.5, 0.0, 20.0, "below this expected weight the wrist cannot tell held from dropped [N]: the hold goes unchecked and the metrics say so (hold_checked_by 'nothing'); a light object's finger angles and gauges read the same held or left behind")
    i_limit: float = param(0.1, 0.0, 0.5, "clip of the pose integral, added past the speed cap, that takes up a heavy payload's sag (0.02 and inside the cap = the old law)")
    settle_s: float = param(0.3, 0.0, 3.0, "hold still this long after the lift before reading the payload [s]")
    accel: float = param(0.3, 0.0, 10.0, "ramp the lift's speed up at this rate [m/s^2] (0 = at once), so a held object is not jerked out of a friction grasp")
    min_density: float = param(300.0, 10.0, 3000.0, "with the mass unknown, the least density assumed of the perceived volume [kg/m^3] (hollow tubes, packaged goods and wood: 300-900): an object heavier than min_payload_n at it fails the hold when the wrist feels less")
    nominal_density: float = param(1000.0, 10.0, 10000.0, "with the mass unknown, the density taken for the perceived volume to judge whether the wrist can weigh the object (sequence's light-object choice) [kg/m^3]: water's, within common plastics' 900-1400")


@dataclass(frozen=True)
class TransportParams:
    destination: tuple = param((0.0, 0.0, 0.0), -2.0, 2.0, "palm position to carry to [m, base frame]; all zero = offset from here", size=3)
    offset: tuple = param((0.0, 0.12, 0.0), -0.6, 0.6, "used when destination is all zero: move by this [m]", size=3)
    speed: float = param(0.10, 0.01, 0.5, "transport speed [m/s]")
    hold_torque: float = param(1.5, 0.1, 1.8, "finger torque while holding [N m]")
    squeeze_advance: float = param(0.25, 0.0, 1.0, "finger goals this far past the grasp while holding [rad]")
    i_limit: float = param(0.1, 0.0, 0.5, "clip of the pose integral, added past the speed cap, that takes up a heavy payload's sag")
    accel: float = param(0.3, 0.0, 10.0, "ramp the transport's speed up at this rate [m/s^2] (0 = at once; see LiftParams.accel)")
    restart_stalled: bool = param(False, doc="send the hold's goals again to a finger that stalled on the object since the lift, so its puck pushes on (False: it holds where it stalled). Off by default: a restarted finger builds its servo lead into a heavy object until the clutch breaks away past the strain limit; pick_place sets it for thin or light objects, whose hold is gentler")


def squeeze(state, torque: float, advance: float = 0.25, grasp_motor: np.ndarray | None = None,  # noqa: ANN001, ANN201
            closed: np.ndarray | None = None):
    """Hold the grasp: finger goals `advance` [rad] past where the finger motors were when
    the fingers closed on the object (`grasp_motor`, remembered by the grasp; else where
    they are now), at `torque`. From the grasp, not from now: the lift's and the
    transport's squeezes do not add up. In motor units, not inner angles: after a
    breakaway the motor is past the inner angle (HandState.motor_position), and a goal
    from the inner angle would open the distal links (it did, until 2026-12-16)."""
    h = state.robot.hand
    base = h.motor_position() if grasp_motor is None else np.asarray(grasp_motor, float)
    # a finger the grasp closed all the way (`closed`) is not on the object: driven on,
    # it only presses into the other fingers (Maglite trial 41: F3's gauge from 850
    # to 1500 counts at once as the lift began)
    adv = np.where(np.asarray(closed, bool), 0.0, advance) if closed is not None else advance
    return finger_cmd(np.minimum(base + adv, 2.4), h.spread, 0.5, torque)


def lift(ctx: Context, raw: dict) -> Prim:
    p = parse(LiftParams, raw)
    state = yield Action()
    return (yield from lifting(ctx, p, state))


def lifting(ctx: Context, p: LiftParams, state) -> Prim:  # noqa: ANN001
    robot = ctx.robot
    n = _surface_normal(ctx)
    pose = robot.palm_pose()
    start = pose.pos.copy()
    target = start + n * p.height
    support = payload_support(ctx)
    ok = yield from move_to_pose(ctx, target, pose.rot, speed=p.speed, hand=squeeze(state, p.hold_torque, p.squeeze_advance, ctx.memory.get("grasp_motor"),
                                                                                         ctx.memory.get("grasp_closed")),
                                 timeout_s=p.height / p.speed * 3 + 2, first=state,
                                 i_limit=p.i_limit, i_after_cap=p.i_limit > 0.02, support=support, record="lift", accel=p.accel)
    state = yield from hold_for(p.settle_s, support=support, ctx=ctx)  # come to rest before reading the wrist
    ff = ForceFilter(ctx.dt, cutoff_hz=5.0)
    for _ in range(states_in(ctx.dt, 0.12)):  # 120 ms to read the payload through the filter
        state = yield Action(xdot=np.zeros(6), load=support.update(state, robot.ft_rotation()))
        fw = ff.update(state, robot.ft_rotation())
    lifted = float(np.dot(robot.palm_pose().pos - start, n))
    metrics: dict = {"lift_height_m": lifted, "hold_checked_by": "nothing"}
    f_free = ctx.memory.get("f_free")
    expected = expected_weight(ctx)
    ctx.memory.pop("lift_payload_n", None)
    if f_free is not None:
        payload = float(np.dot(fw - f_free, np.array([0, 0, 1.0])))  # the arm holds it up
        metrics["payload_n"] = payload
        ctx.memory["lift_payload_n"] = payload  # the release's check, when the mass is unknown
        if expected is not None and expected >= p.min_payload_n:
            metrics["hold_checked_by"] = "wrist"
            if payload < p.min_payload_fraction * expected:
                return Outcome(False, "lift", f"object not held: wrist feels {payload:.2f} N of "
                               f"{expected:.2f} N expected", metrics)
        elif expected is None:  # no mass perceived: the wrist weighs it now
            least = volume_weight(ctx, p.min_density)
            if payload >= p.min_payload_n:
                metrics["hold_checked_by"] = "wrist"
            elif least is not None and least >= p.min_payload_n:
                metrics["hold_checked_by"] = "wrist"
                return Outcome(False, "lift", f"object not held: wrist feels {payload:.2f} N, under "
                               f"{p.min_payload_n:g} N; its perceived volume at {p.min_density:g} kg/m^3 "
                               f"weighs {least:.2f} N", metrics)
    if not ok and lifted < 0.8 * p.height:
        return Outcome(False, "lift", f"lifted only {lifted:.3f} m of {p.height:g} m", metrics)
    return Outcome(True, "lift", "", metrics)


def payload_support(ctx: Context) -> PayloadSupport:
    """The payload support of this sequence (made by the lift, used until the release)."""
    sup = ctx.memory.get("support")
    if sup is None:
        expected = expected_weight(ctx)
        cap = 1.5 * expected + 1.0 if expected is not None else 15.0
        sup = ctx.memory["support"] = PayloadSupport(ctx.dt, ctx.memory.get("f_free"), cap)
    return sup


def expected_weight(ctx: Context) -> float | None:
    """The perceived object's weight [N] (its spec's mass), None when unknown."""
    spec = (ctx.perception or {}).get("mass")
    return None if spec is None else float(spec) * G


def volume_weight(ctx: Context, density: float) -> float | None:
    """The weight [N] of the perceived volume at `density` [kg/m^3], None when no volume is known."""
    v = (ctx.perception or {}).get("volume")
    return None if v is None else float(v) * density * G


def transport(ctx: Context, raw: dict) -> Prim:
    p = parse(TransportParams, raw)
    state = yield Action()
    return (yield from transporting(ctx, p, state))


def transporting(ctx: Context, p: TransportParams, state) -> Prim:  # noqa: ANN001
    pose = ctx.robot.palm_pose()
    dest = np.array(p.destination)
    if not np.any(dest):
        dest = pose.pos + np.array(p.offset)
    ctx.memory["destination"] = dest.copy()
    hold = squeeze(state, p.hold_torque, p.squeeze_advance, ctx.memory.get("grasp_motor"), ctx.memory.get("grasp_closed"))
    if not p.restart_stalled:
        hold = held_where_stalled(hold, state)
    ok = yield from move_to_pose(ctx, dest, pose.rot, speed=p.speed, hand=hold,
                                 timeout_s=_fast.norm(dest - pose.pos) / p.speed * 3 + 2, first=state,
                                 i_limit=p.i_limit, i_after_cap=p.i_limit > 0.02, support=payload_support(ctx),
                                 record="transport", accel=p.accel)
    err = float(_fast.norm(ctx.robot.palm_pose().pos - dest))
    if not ok and err > 0.015:
        return Outcome(False, "transport", f"did not reach the destination ({err:.3f} m off)",
                       {"transport_error_m": err})
    return Outcome(True, "transport", "", {"transport_error_m": err})
