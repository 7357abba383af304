"""The launch: the hand pre-shaped to cage the perceived object and brought, up and over, then
down a guarded descent, to hover above its support surface."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grasp_hal.control import _fast
from grasp_hal.control.goals import Action, Context, Outcome, Prim
from grasp_hal.control.osc import pose_error
from grasp_hal.control.params import param, parse
from grasp_hal.control.perception import grasp_station, thick_station
from grasp_hal.control.primitives.fingers import finger_cmd
from grasp_hal.control.primitives.palm_motion import GuardTripped, measure_free_force, move_to_pose
from grasp_hal.control.primitives.perceiving import need_perception
from grasp_hal.control.primitives.preshape import choose_preshape, launch_pose
from grasp_hal.control.primitives.sensing import ForceFilter, StrainWatch, states_in


@dataclass(frozen=True)
class LaunchParams:
    hover: float = param(0.03, 0.005, 0.2, "fingertips above the perceived surface at launch [m]")
    speed: float = param(0.16, 0.01, 0.5, "approach speed [m/s]")
    com_bias: float = param(1.0, 0.0, 1.0, "centre the hand this far from the object origin toward its centre of mass")
    position_margin: float = param(0.03, 0.0, 0.1, "perception error the pre-shape must cage [m]")
    settle_timeout_s: float = param(6.0, 0.5, 60.0, "time to settle at the hover pose to 4 mm / 0.01 rad [s]")
    near_enough_m: float = param(0.015, 0.0, 0.05, "after that, go on to the landing if within this of the hover pose [m]")
    near_enough_rad: float = param(0.04, 0.0, 0.2, "and within this of its orientation [rad]")
    cup_spread: float = param(0.5, 0.0, 1.0, "spread of the cup pre-shape [rad]: F1 and F2 this far apart along the long axis resist the object pitching about its cross axis in the grasp")
    station: bool = param(False, doc="centre the hand at a station chosen from the perceived parts (nearest the centre of mass with no wider part in the fingers' way); False: at the centre of mass. Off by default: an off-centre pinch pivots under the object's weight and the object falls over at the release")
    station_margin: float = param(0.01, 0.0, 0.1, "perception error along the long axis the station keeps clear of protruding parts [m]")
    station_span: float = param(0.045, 0.0, 0.15, "with `station`: the fingertips reach this far either side of the station along the long axis [m]")
    avoid_protrusions: bool = param(True, doc="when a wider part (a hammer's head) lies within clear_span + station_margin of the hand's centre, where F1 or F2 would land on it, move to the nearest station clear of it and close the spread to clear_spread, so the fingers close on the handle")
    clear_span: float = param(0.033, 0.0, 0.15, "F1/F2's reach along the long axis with the spread at clear_spread: the knuckles 25 mm either side of the centre and the 8 mm fingertip [m]")
    clear_spread: float = param(0.0, 0.0, 1.0, "the cup's spread at such a station [rad] (0: F1 and F2 side by side)")
    thin_part: float = param(0.008, 0.0, 0.05, "when the centre of mass is on or near a part thinner than this half-width (a screwdriver's shaft beside its handle), grasp at the nearest station at least this thick instead [m], where the fingertips have something to close on; 0 = always at the centre of mass")
    thin_margin: float = param(0.02, 0.0, 0.1, "that station keeps this far along the axis from the thin part [m] (the perception error)")
    descent_speed: float = param(0.04, 0.005, 0.25, "speed of the last 8 cm down to the hover pose [m/s] (a fingertip meeting the surface early meets it at this speed)")
    guard_strain: float = param(80.0, 5.0, 1000.0, "the descent to the hover pose stops at this strain change [counts] (a fingertip met the surface early: the perceived surface was too low)")
    guard_force: float = param(8.0, 0.5, 30.0, "or at this change of the wrist force [N], above what the hand's own acceleration makes (3 N starting the descent; OWD's guarded move: 6 N)")
    guard_retreat: float = param(0.015, 0.0, 0.1, "after a stop, back off this far along the surface normal before the landing [m]")
    local_cage: float = param(0.7, 0.0, 1.0, "cage the cross-section at the station instead of the bounding box when it is below this fraction of the box's half-width (0 = always the box)")



def launch(ctx: Context, raw: dict) -> Prim:
    p = parse(LaunchParams, raw)
    need_perception(ctx)
    state = yield Action()
    return (yield from launching(ctx, p, state))


def launching(ctx: Context, p: LaunchParams, state) -> Prim:  # noqa: ANN001
    per = ctx.perception
    assert per is not None
    extent = np.array(per["extent"], float)
    gp = p.com_bias * np.asarray(per["com"], float)
    thick_x = thick_station(per, p.thin_part, p.thin_margin) if not p.station else None
    if thick_x is not None:
        gp = np.array([thick_x, gp[1], gp[2]])
    if p.station:
        x, w = grasp_station(per, finger_span=p.station_span, margin=p.station_margin,
                             min_width=p.thin_part, hold_margin=p.thin_margin)
        gp = np.array([x, gp[1], gp[2]])
        if w < p.local_cage * extent[1]:
            extent = np.array([extent[0], w, extent[2]])
    spread, cleared = p.cup_spread, False
    if p.avoid_protrusions and not p.station:
        x, w = grasp_station(per, finger_span=p.clear_span, margin=p.station_margin, near=float(gp[0]))
        if abs(x - float(gp[0])) > 1e-6:  # a wider part in the fingers' way: move off it
            cleared, spread = True, p.clear_spread
            gp = np.array([x, gp[1], gp[2]])
            if w < p.local_cage * extent[1]:
                extent = np.array([extent[0], w, extent[2]])
    ctx.memory["station_cleared"] = cleared
    pre = choose_preshape(extent, p.position_margin, spread)
    centre = per["pos"] + per["rot"] @ gp
    pos, rot = launch_pose(centre, per["rot"], per["surface_point"], per["surface_normal"], pre,
                           p.hover, current_x=ctx.robot.palm_pose().rot[:, 0])
    hand = finger_cmd((pre.inner,) * 3, pre.spread, 1.5, 1.0)
    # up and over first, then down to the hover pose, so the fingers do not sweep the object
    above = pos + per["surface_normal"] * 0.08
    ok = yield from move_to_pose(ctx, above, rot, speed=p.speed, hand=hand, first=state, tol=0.01)
    residual = None
    guarded, guard = False, None
    if ok:
        # a guarded descent: a fingertip meeting the surface before the hover pose (a
        # long object's tilt error puts its perceived surface centimetres low at one
        # end) stops it; the landing then starts from just above
        guard = _Guard(ctx, p)
        for _ in range(states_in(ctx.dt, 0.03)):
            state = yield Action(xdot=np.zeros(6))
            guard.reference(state)
        # the gauges in free air: the strain governor's reference, so it judges the
        # fingers' load, not the change from the fingertips resting on the surface
        ctx.memory["strain_free"] = guard.sw.ref.copy() if guard.sw.ref is not None else None
        try:
            ok = yield from move_to_pose(ctx, pos, rot, speed=p.descent_speed, ang_tol=0.01,
                                         timeout_s=p.settle_timeout_s, guard=guard.tripped)
        except GuardTripped:
            guarded, ok = True, True
            back = ctx.robot.palm_pose().pos + per["surface_normal"] * p.guard_retreat
            yield from move_to_pose(ctx, back, rot, speed=p.speed / 4, tol=0.002, timeout_s=2.0)
        if not ok:  # not settled to the fine tolerance (e.g. a finger resting on the object):
            # near enough is enough, the compliant landing takes up the rest
            pose = ctx.robot.palm_pose()
            e = pose_error(pose.pos, pose.rot, pos, rot)
            residual = float(_fast.norm(e[:3]))
            ok = residual < p.near_enough_m and float(_fast.norm(e[3:])) < p.near_enough_rad
    ctx.memory["preshape"] = pre
    if ok:  # hold still, then take the free-hand wrist force as the payload reference
        state = yield from measure_free_force(ctx)
    if not ok:
        return Outcome(False, "launch", "could not reach the launch pose", {})
    out = {"preshape": pre.kind, "preshape_inner": pre.inner, "launch_guarded": guarded,
           "station_x": float(gp[0]), "station_cleared": cleared}
    if guard is not None:
        out["max_strain_delta"] = guard.sw.max_delta.tolist()
    if residual is not None:
        out["launch_residual_m"] = residual
    return Outcome(True, "launch", "", out)


class _Guard:
    """Contact during the launch's descent: a strain change (any finger) or a wrist
    force change from references taken at rest above the hover pose."""

    def __init__(self, ctx: Context, p: LaunchParams) -> None:
        self.ctx, self.p = ctx, p
        self.sw = StrainWatch(p.guard_strain, 4095.0, ctx.dt)
        self.n_ref = states_in(ctx.dt, 0.03)
        self.ff = ForceFilter(ctx.dt)
        self.f0: np.ndarray | None = None

    def reference(self, state) -> None:  # noqa: ANN001
        self.sw.record_ref(state, self.n_ref)
        self.f0 = self.ff.update(state, self.ctx.robot.ft_rotation()).copy()

    def tripped(self, state) -> bool:  # noqa: ANN001
        self.sw.update(state)
        f = self.ff.update(state, self.ctx.robot.ft_rotation())
        assert self.f0 is not None
        return bool(self.sw.contact.any() or _fast.norm(f - self.f0) > self.p.guard_force)
