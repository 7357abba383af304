"""pick_and_place = launch -> land -> grasp -> lift -> transport -> release, with retries."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from grasp_hal.control.goals import Action, Context, Outcome, Prim
from grasp_hal.control.params import ParamError, param, parse
from grasp_hal.control.primitives.grasping import GraspParams, governor, grasping
from grasp_hal.control.primitives.landing import LandParams, landing
from grasp_hal.control.primitives.launching import LaunchParams, launching
from grasp_hal.control.primitives.perceiving import look_again, need_perception
from grasp_hal.control.primitives.preshape import (
    THIN_ATTRACT,
    THIN_SQUEEZE,
    auto_grasp_mode,
    flat_distal_inner,
    thin_object,
)
from grasp_hal.control.primitives.recovery import back_off, retryable
from grasp_hal.control.primitives.release import ReleaseParams, releasing
from grasp_hal.control.primitives.strain_governor import governed
from grasp_hal.control.primitives.transport import (
    LiftParams,
    TransportParams,
    expected_weight,
    lifting,
    transporting,
    volume_weight,
)


@dataclass(frozen=True)
class PickPlaceParams:
    grasp_mode: str = param("auto", choices=("auto", "pinch", "envelop"), doc="grasp used; auto = chosen from the perceived object's shape (control/primitives/preshape.py: auto_grasp_mode, thin_object)")
    destination: tuple = param((0.0, 0.0, 0.0), -2.0, 2.0, "palm position to carry to; all zero = offset", size=3)
    offset: tuple = param((0.0, 0.12, 0.0), -0.6, 0.6, "carry by this when destination is zero [m]", size=3)
    lift_height: float = param(0.12, 0.01, 0.4, "lift height [m]")
    retries: int = param(1, 0, 3, "further attempts [count] after a landing that tilted or found no surface, a missed grasp or a lift that feels no payload: back off and launch again, with a fresh look when there is one (recovery.py). An addition to the paper, whose Table 1 counts one attempt; the reply's `attempts` lists them")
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
    need_perception(ctx)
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
        if attempt >= p.retries or not retryable(name, out):
            return Outcome(False, name, out.reason, metrics)
        attempt += 1
        metrics["stage_running"] = "back_off"
        why, state = yield from back_off(ctx, p, state, metrics)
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
