"""pick_and_place = launch -> land -> grasp -> lift -> transport -> release."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from grasp_hal.control import _fast
from grasp_hal.control.goals import Action, Context, Outcome
from grasp_hal.control.osc import pose_error
from grasp_hal.control.params import ParamError, param, parse
from grasp_hal.control.perception import grasp_station, thick_station
from grasp_hal.control.primitives.common import (
    ForceFilter,
    GuardTripped,
    Prim,
    StrainWatch,
    finger_cmd,
    governed,
    look_again,
    measure_free_force,
    move_to_pose,
    states_in,
)
from grasp_hal.control.primitives.grasping import GraspParams, governor, grasping
from grasp_hal.control.primitives.landing import LandParams, landing
from grasp_hal.control.primitives.preshape import (
    THIN_ATTRACT,
    THIN_SQUEEZE,
    auto_grasp_mode,
    choose_preshape,
    fingertip_offset,
    flat_distal_inner,
    launch_pose,
    thin_object,
)
from grasp_hal.control.primitives.release import ReleaseParams, releasing
from grasp_hal.control.primitives.transport import (
    LiftParams,
    TransportParams,
    expected_weight,
    lifting,
    transporting,
    volume_weight,
)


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
    station: bool = param(False, doc="centre the hand along the long axis at a station chosen from the perceived parts (nearest the centre of mass where no part wider than the one under the hand is in the fingers' way: off a hammer's head); False = at the centre of mass. Off by default: an off-centre pinch pivots under the object's weight, its heavy end hangs, touches first at the release and the object falls over")
    station_margin: float = param(0.01, 0.0, 0.1, "perception error along the long axis the station keeps clear of protruding parts [m]")
    station_span: float = param(0.045, 0.0, 0.15, "with `station`: the fingertips reach this far either side of the station along the long axis [m]")
    avoid_protrusions: bool = param(True, doc="when a part wider than the one under the hand (a hammer's head) lies within clear_span + station_margin of the hand's centre along the long axis, where F1 or F2 would land on it or beyond it, centre the hand at the nearest station clear of it, close the cup's spread to clear_spread and cage the cross-section there, so the fingers close on the handle and not on the head")
    clear_span: float = param(0.033, 0.0, 0.15, "F1/F2's reach along the long axis with the spread at clear_spread: the knuckles 25 mm either side of the centre and the 8 mm fingertip [m]")
    clear_spread: float = param(0.0, 0.0, 1.0, "the cup's spread at such a station [rad] (0: F1 and F2 side by side)")
    thin_part: float = param(0.008, 0.0, 0.05, "when the centre of mass is on or near a part thinner than this half-width (a screwdriver's shaft beside its handle), grasp at the nearest station at least this thick instead [m], where the fingertips have something to close on; 0 = always at the centre of mass")
    thin_margin: float = param(0.02, 0.0, 0.1, "that station keeps this far along the axis from the thin part [m] (the perception error)")
    descent_speed: float = param(0.04, 0.005, 0.25, "speed of the last 8 cm down to the hover pose [m/s] (a fingertip meeting the surface early meets it at this speed)")
    guard_strain: float = param(80.0, 5.0, 1000.0, "the descent to the hover pose stops at this strain change [counts] (a fingertip met the surface early: the perceived surface was too low)")
    guard_force: float = param(8.0, 0.5, 30.0, "or at this change of the wrist force [N], above what the hand's own acceleration makes (3 N starting the descent; OWD's guarded move: 6 N)")
    guard_retreat: float = param(0.015, 0.0, 0.1, "after a stop, back off this far along the surface normal before the landing [m]")
    local_cage: float = param(0.7, 0.0, 1.0, "cage the cross-section at the station instead of the bounding box when it is below this fraction of the box's half-width (0 = always the box)")


def _need_perception(ctx: Context) -> None:
    if ctx.perception is None:
        from grasp_hal.control.params import ParamError

        raise ParamError("perceived: no perceived object pose in the request and none from the "
                         "perception topic (run sim/reset, or pass {\"perceived\": {\"pos\", \"quat\"}})")


def launch(ctx: Context, raw: dict) -> Prim:
    p = parse(LaunchParams, raw)
    _need_perception(ctx)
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


@dataclass(frozen=True)
class PickPlaceParams:
    grasp_mode: str = param("auto", choices=("auto", "pinch", "envelop"), doc="grasp used; auto = chosen from the perceived object's shape (control/primitives/preshape.py: auto_grasp_mode, thin_object)")
    destination: tuple = param((0.0, 0.0, 0.0), -2.0, 2.0, "palm position to carry to; all zero = offset", size=3)
    offset: tuple = param((0.0, 0.12, 0.0), -0.6, 0.6, "carry by this when destination is zero [m]", size=3)
    lift_height: float = param(0.12, 0.01, 0.4, "lift height [m]")
    retries: int = param(1, 0, 3, "further attempts [count] after a landing that turned the palm past max_tilt_deg or found no surface (a fingertip landed on the object), a grasp that missed, or a lift that feels no payload: put the hand back down, open, back off and try again from the launch, with a fresh perceived pose when look_again gets one (after a landing from the same station; otherwise centred elsewhere: at the centre of mass after a station off a protruding part, else at LaunchParams.station's rule). An addition to the paper, whose Table 1 counts one attempt: the reply's `attempts` lists them")
    backoff_force: float = param(6.0, 1.0, 30.0, "the retry's put-down stops at this change of the wrist force [N] (something still held touched down)")
    backoff_strain: float = param(300.0, 20.0, 1500.0, "and at this strain change [counts]; the back-off fails above the grasp's strain limit")
    backoff_clearance: float = param(0.01, 0.0, 0.05, "the fingertips of the opened pre-shape stay this far above where the grasp had them [m]: the hand rises by the pre-shape's extra reach before it opens")
    backoff_rise: float = param(0.06, 0.0, 0.2, "then rise this far along the surface normal before the next launch [m]")
    look_again: bool = param(True, doc="before a retry, with the hand backed off, ask the perception source to look again (key `perceive`; the failed attempt may have moved the object); without an answer within look_wait the retry uses the first perceived pose")
    look_wait: float = param(0.2, 0.02, 2.0, "robot time the hand waits, still, for the fresh look [s] (the same whatever the answer's wall-clock delay, so a lockstep trial stays the same trial)")


STAGE_PARAMS = {"launch": LaunchParams, "land": LandParams, "grasp": GraspParams,
                "lift": LiftParams, "transport": TransportParams, "release": ReleaseParams}


def stage_params(raw: dict) -> tuple[PickPlaceParams, dict]:
    """Parse a pick_and_place request: its own parameters, and per-stage maps
    (``{"grasp": {"f_attract": 4}}``) of the stages' parameters."""
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise ParamError(f"params: expected a map, got {type(raw).__name__}")
    own = {k: v for k, v in raw.items() if k not in STAGE_PARAMS}
    names = {f.name for f in dataclasses.fields(PickPlaceParams)}
    if set(own) - names:  # as parse's error, naming the stage maps that are allowed too
        raise ParamError(f"params: unknown parameter(s) {sorted(set(own) - names)}; allowed: {sorted(names)}, "
                         f"or a map of a stage's parameters: {sorted(STAGE_PARAMS)}")
    p = parse(PickPlaceParams, own)
    per = {}
    for name, cls in STAGE_PARAMS.items():
        sub = raw.get(name)
        sub = {} if sub is None else (dict(sub) if isinstance(sub, dict) else sub)
        if name == "lift" and isinstance(sub, dict):
            sub.setdefault("height", p.lift_height)
        elif name == "transport" and isinstance(sub, dict):
            sub.setdefault("destination", list(p.destination))
            sub.setdefault("offset", list(p.offset))
        per[name] = parse(cls, sub, prefix=f"params.{name}")
    return p, per


def _grasp_choice(ctx: Context, p: PickPlaceParams, g: GraspParams, given: dict) -> GraspParams:
    """The grasp's mode: as asked, or with grasp_mode auto chosen from the perceived
    shape where the request's grasp map does not set it."""
    if p.grasp_mode != "auto":
        return dataclasses.replace(g, mode=p.grasp_mode)
    if "mode" not in given:
        g = dataclasses.replace(g, mode=auto_grasp_mode(ctx.perception))
    return g


def _object_choice(ctx: Context, per: dict, raw: dict) -> dict:
    """The stage parameters that follow from the perceived object, where the
    request's stage maps do not set them. A thin object: fingertips with flat end
    faces (GraspIt's distal link, robot_model.mjcf) ride up over an object lower
    than the face, so close only until the distal links lie flat, keep pushing
    after contact, press the tips on the table. A thin or a light one (weighing
    less than the lift's min_payload_n, what the wrist can tell): hold it where it
    was pinched (THIN_SQUEEZE), since driving the fingers on past the pinch only
    pushes it about, and let the transport send that hold again to the fingers
    that stalled (restart_stalled: a push of THIN_SQUEEZE at most, which the
    enveloped cellphone needs to stay in the hand)."""
    thin = thin_object(ctx.perception)
    weight = expected_weight(ctx)
    if weight is None:  # no mass perceived: the perceived volume at a nominal density
        weight = volume_weight(ctx, per["lift"].nominal_density)
    light = weight is not None and weight < per["lift"].min_payload_n
    choice: dict[str, dict] = {}
    if thin:
        choice["grasp"] = {"push_on_contact": True, "final_inner": flat_distal_inner(), "f_attract": THIN_ATTRACT}
    if thin or light:
        choice["lift"] = {"squeeze_advance": THIN_SQUEEZE}
        choice["transport"] = {"squeeze_advance": THIN_SQUEEZE, "restart_stalled": True}
    out = dict(per)
    for name, values in choice.items():
        given = (raw or {}).get(name) or {}
        out[name] = dataclasses.replace(per[name], **{k: v for k, v in values.items() if k not in given})
    return out


def pick_and_place(ctx: Context, raw: dict) -> Prim:
    p, per = stage_params(raw)
    _need_perception(ctx)
    state = yield Action()
    metrics: dict = ctx.progress  # kept in the reply if the goal ends early
    metrics["stages"] = {}
    per = _object_choice(ctx, per, raw)
    grasp_p = _grasp_choice(ctx, p, per["grasp"], (raw or {}).get("grasp") or {})
    metrics["grasp_mode"] = grasp_p.mode
    stages = [
        ("launch", lambda s: launching(ctx, per["launch"], s)),
        ("land", lambda s: landing(ctx, per["land"], s)),
        ("grasp", lambda s: governed(grasping(ctx, grasp_p, s), _new_governor(ctx, grasp_p), "grasp")),
        ("lift", lambda s: governed(lifting(ctx, per["lift"], s), ctx.memory["strain_governor"], "lift")),
        ("transport", lambda s: governed(transporting(ctx, per["transport"], s), ctx.memory["strain_governor"],
                                         "transport")),
        ("release", lambda s: releasing(ctx, per["release"], s)),
    ]
    metrics["attempts"] = []
    attempt = 0
    while True:
        _new_attempt(metrics)
        out, name, state = yield from _attempt(ctx, stages, metrics, state)
        lp = per["launch"]
        metrics["attempts"].append({"stage": name, "reason": out.reason, "station": lp.station,
                                    "station_cleared": bool(ctx.memory.get("station_cleared")),
                                    "station_x": metrics.get("station_x")})
        if out.success:
            return Outcome(True, "done", "", metrics)
        if attempt >= p.retries or not _retryable(name, out):
            return Outcome(False, name, out.reason, metrics)
        attempt += 1
        metrics["stage_running"] = "back_off"
        why, state = yield from _back_off(ctx, p, state, metrics)
        metrics.pop("stage_running")
        if why:
            return Outcome(False, name, f"{out.reason}; no retry: {why}", metrics)
        if p.look_again:
            looked, state = yield from look_again(ctx, state, p.look_wait)
            metrics["attempts"][-1]["looked_again"] = looked
            if looked:
                metrics["attempts"][-1]["perceived_pos"] = np.asarray(ctx.perception["pos"]).tolist()
        # the other station: the centre of mass after one moved off a protruding part,
        # else the station rule (LaunchParams.station); after a landing that failed, the
        # same station (the landing, not the station, went wrong: the fresh look's
        # pose is another launch)
        if name != "land":
            if ctx.memory.get("station_cleared"):
                lp = dataclasses.replace(lp, avoid_protrusions=False)
            else:
                lp = dataclasses.replace(lp, station=not lp.station)
        per = dict(per, launch=lp)
        stages[0] = ("launch", lambda s, lp=per["launch"]: launching(ctx, lp, s))


def _new_governor(ctx: Context, g: GraspParams):  # noqa: ANN202
    """One strain governor per attempt, from its grasp's start to its transport's end."""
    gov = ctx.memory["strain_governor"] = ctx.watch(governor(g, ctx.memory.get("strain_free")))
    return gov


_KEEP = ("attempts", "grasp_mode", "max_strain_delta", "max_wrist_force_n", "torque_scale_min")


def _new_attempt(metrics: dict) -> None:
    """Start an attempt's metrics: the earlier attempt's stages move to its entry in
    `attempts`; the maxima (strain, wrist force) stay, over every attempt."""
    if metrics.get("stages") and metrics["attempts"]:
        metrics["attempts"][-1]["stages"] = metrics["stages"]
    for k in [k for k in metrics if k not in _KEEP]:
        del metrics[k]
    metrics["stages"] = {}


def _attempt(ctx: Context, stages: list, metrics: dict, state):  # noqa: ANN001, ANN202
    """Run the stages in turn; (outcome, last stage, state)."""
    for name, fn in stages:
        t_stage = state.robot.t
        metrics["stage_running"] = name  # what an abort interrupted
        out = yield from fn(state)
        metrics.pop("stage_running")  # it ended by itself
        metrics["stages"][name] = {"success": out.success, "reason": out.reason, **out.metrics,
                                   "duration_s": ctx.last_t - t_stage}
        for k, v in out.metrics.items():
            if k == "max_strain_delta":
                metrics[k] = list(np.maximum(metrics.get(k, [0, 0, 0]), v))
            elif k == "max_wrist_force_n":
                metrics[k] = max(metrics.get(k, 0.0), v)
            elif k == "torque_scale_min":  # over every attempt, like the maxima
                metrics[k] = min(metrics.get(k, 1.0), v)
            else:
                metrics[k] = v
        if not out.success:
            return out, name, state
        state = yield Action(xdot=np.zeros(6))
    return out, "done", state


def _retryable(stage: str, out: Outcome) -> bool:
    """A failure that leaves the object on the table and the hand free: a landing
    that turned the palm too far or found no surface, a grasp that closed on
    nothing, a lift that feels no payload. Not a limit, a fault or a timeout."""
    if stage == "grasp":
        return "missed" in out.reason or "closed on nothing" in out.reason
    if stage == "land":  # a fingertip landed on the object, and the palm turned about it
        return out.reason.startswith(("palm tilted", "no contact of all fingers"))
    return stage == "lift" and out.reason.startswith("object not held")


def _back_off(ctx: Context, p: PickPlaceParams, state, metrics: dict):  # noqa: ANN001, ANN202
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
    if float(np.max(sw.max_delta)) > 1500.0:
        return report("strain above the limit while backing off"), state
    hand = finger_cmd((inner,) * 3, state.robot.hand.spread, 0.8, 1.0)
    t0 = state.robot.t
    while state.robot.t - t0 < 1.2:  # open, watching the strain
        sw.update(state)
        if float(np.max(sw.max_delta)) > 1500.0:
            return report("strain above the limit while opening"), state
        state = yield Action(xdot=np.zeros(6), hand=hand)
        hand = None
    ok = yield from move_to_pose(ctx, robot.palm_pose().pos + n * p.backoff_rise, rot, speed=0.08,
                                 tol=0.01, timeout_s=4.0)
    state = yield Action(xdot=np.zeros(6))
    for k in ("grasp_palm_pos", "grasp_motor", "grasp_closed", "support", "f_free", "strain_governor"):
        ctx.memory.pop(k, None)  # the next attempt's own
    return report("" if ok else "could not rise clear of the object"), state
