"""The controller's core: one goal at a time, a command every tick.

`Engine.step(state)` is called on every state message and returns the command
for that tick. When the driver publishes a state every period, the command is
Eq. 2's torque (the driver refreshes its damping); when it publishes every
n-th period (the controller slower than the driver), it is the joint reference
of Eq. 2 (dq_d, its derivative and K_qd, or the hold's posture and gains),
which the driver's joint servo tracks every period with the model's computed
torque (`runtime.joint_servo`). With no goal it holds the arm (gravity compensation and a joint
PD on the posture latched when the goal ended) and the fingers. A goal is a
primitive: a generator that receives each state and yields an `Action` (a hand
velocity screw through Eq. 1-2, or a hold, plus a hand command); it returns an
`Outcome`. The transport (Zenoh) lives in services/, not here.
"""

from __future__ import annotations

import math
import threading
import time
import uuid
from collections.abc import Callable, Generator
from dataclasses import dataclass
from typing import Any

import numpy as np

from grasp_hal.control.goals import Action, Context, Outcome, PrimitiveFn
from grasp_hal.control.osc import OperationalSpaceController
from grasp_hal.control.params import ParamError
from grasp_hal.hal.arm import WAM7_LIMITS, ArmCommand
from grasp_hal.hal.hand import HandCommand
from grasp_hal.hal.messages import MAX_DDQ_REF, MAX_DQ_REF, CommandMsg, JointReference, Mode, StateMsg
from grasp_hal.robot_model.dynamics import RobotModel

HOLD_KP = np.array([300.0, 600.0, 200.0, 150.0, 20.0, 20.0, 4.0])
HOLD_KD = np.array([15.0, 25.0, 8.0, 5.0, 0.8, 0.8, 0.1])
_ZERO7 = np.zeros(7)
_ZERO7.setflags(write=False)


class EngineError(Exception):
    """A request the engine refuses; `code` is one of bad_request, unknown_primitive, busy, not_ready."""

    def __init__(self, code: str, message: str) -> None:
        super().__init__(message)
        self.code = code
        self.message = message


@dataclass
class Goal:
    id: str
    name: str
    gen: Generator[Action, StateMsg, Outcome]
    ctx: Context
    started_wall: float
    started_t: float | None = None
    outcome: Outcome | None = None
    cancel_reason: str | None = None
    ran: bool = False  # has seen an ACTIVE tick
    fresh_perception: dict[str, Any] | None = None  # a look asked for, applied at the next tick
    looks: int = 0  # looks asked for (Action.perceive); an answer names the one it answers


class Engine:
    """Runs primitives on the robot model; thread-safe start/cancel."""

    def __init__(self, primitives: dict[str, PrimitiveFn] | None = None, dt: float = 0.002) -> None:
        if primitives is None:
            from grasp_hal.control.primitives import PRIMITIVES

            primitives = PRIMITIVES
        self.primitives = dict(primitives)
        self.dt = dt
        self.robot = RobotModel()
        self.osc = OperationalSpaceController(self.robot, dt=dt)
        self._lock = threading.Lock()
        self._goal: Goal | None = None
        self._pending: Goal | None = None
        self._results: dict[str, dict[str, Any]] = {}
        self._series: dict[str, dict[str, list[Any]]] = {}
        self._hold_q: np.ndarray | None = None
        self._hand_cmd: HandCommand | None = None
        self.last_state: StateMsg | None = None
        self.perception: dict[str, Any] | None = None
        #: called with (goal id, look number, state seq) when a primitive asks to look
        #: again (Action.perceive) at that state; it must not block: the answer comes
        #: back through `deliver_perception` with the same look number
        self.perceiver: Callable[[str, int, int], None] | None = None

    # ------------------------------------------------------------ requests

    @property
    def busy(self) -> bool:
        return self._goal is not None or self._pending is not None

    def start(self, name: str, request: dict[str, Any]) -> str:
        """Validate and queue a goal; returns its id. Raises EngineError."""
        if name not in self.primitives:
            raise EngineError("unknown_primitive",
                              f"unknown primitive {name!r}; available: {sorted(self.primitives)}")
        if not isinstance(request, dict):
            raise EngineError("bad_request", "request: expected a map")
        allowed = {"params", "perceived", "surface"}
        unknown = sorted(set(request) - allowed)
        if unknown:
            raise EngineError("bad_request", f"request: unknown key(s) {unknown}; allowed: {sorted(allowed)}")
        perception = self._perception_from(request)
        params = request.get("params", {})
        if self.last_state is None:
            raise EngineError("not_ready", "no state from the driver yet: is the driver running?")
        mode = self.last_state.mode
        if mode in (Mode.HOLD, Mode.ESTOP, Mode.FAULT):
            raise EngineError(
                "not_ready",
                f"driver is in {mode.value.upper()} ({self.last_state.reason or 'no reason given'}); "
                "re-arm it first (grasp-hal arm)",
            )
        series: dict[str, list[Any]] = {}
        ctx = Context(self.robot, self.osc, perception, series, self.dt)
        try:
            gen = self.primitives[name](ctx, params)
            # run the generator to its first yield lazily; parameter errors surface here
            next(gen)
        except ParamError as exc:
            raise EngineError("bad_request", str(exc)) from None
        except StopIteration as stop:
            raise EngineError("bad_request", f"{name}: finished before starting ({stop.value})") from None
        goal = Goal(uuid.uuid4().hex[:12], name, gen, ctx, time.monotonic())
        with self._lock:
            if self.busy:
                running = (self._goal or self._pending).name  # type: ignore[union-attr]
                raise EngineError("busy", f"busy: primitive {running!r} is running; cancel it or wait")
            self._pending = goal
        return goal.id

    def cancel(self, reason: str = "cancelled by request") -> bool:
        with self._lock:
            g = self._goal or self._pending
            if g is None:
                return False
            g.cancel_reason = reason
            return True

    def result(self, goal_id: str) -> dict[str, Any] | None:
        with self._lock:
            return self._results.get(goal_id)

    def series(self, goal_id: str) -> dict[str, list[Any]] | None:
        return self._series.get(goal_id)

    def deliver_perception(self, goal_id: str, msg: dict[str, Any], look: int) -> bool:
        """The answer to look number `look` of a goal (thread-safe): it replaces the
        goal's perception at its next tick if the primitive is still waiting for it
        (Context.look_open). False if that goal is not running any more or asked for
        another look since. Raises ValueError for a malformed scene."""
        from grasp_hal.control.perception import parse_perception

        parsed = parse_perception(msg)
        with self._lock:
            goal = self._goal
            if goal is None or goal.id != goal_id or goal.looks != look:
                return False
            goal.fresh_perception = parsed
        return True

    def _perception_from(self, request: dict[str, Any]) -> dict[str, Any] | None:
        from grasp_hal.control.perception import parse_perception

        try:
            if "perceived" in request:
                return parse_perception(request)
        except ValueError as exc:
            raise EngineError("bad_request", str(exc)) from None
        return self.perception

    # ---------------------------------------------------------------- tick

    def _set_period(self, state: StateMsg) -> None:
        """The controller's period is the driver's: its period times the states' spacing."""
        dt = state.every * state.period
        if dt > 0 and dt != self.dt:
            self.dt = dt
            self.osc.dt = dt

    def step(self, state: StateMsg) -> CommandMsg:
        """The command for this tick."""
        self.last_state = state
        if state.period > 0 and state.every * state.period != self.dt:
            self._set_period(state)
        if state.every > 1:
            return self._step_servo(state)
        r = state.robot
        goal = self._take_goal(state)
        self.robot.update(r.arm.q, r.arm.dq, r.hand)
        action: Action | None = None
        if goal is not None:
            action = self._advance(goal, state)
        if action is not None and action.xdot is None and action.dq is not None:
            tau = self.osc.torque(r.arm.q, r.arm.dq, np.asarray(action.dq, dtype=float))
            damping = self.osc.gains.k_qd
            self._hold_q = None
        elif action is None or action.xdot is None:
            if self._hold_q is None:
                self._hold_q = r.arm.q.copy()
            if np.abs(self._hold_q - r.arm.q).max() > 0.2:  # the robot was moved (reset)
                self._hold_q = r.arm.q.copy()
            tau = self.robot.bias() + HOLD_KP * (self._hold_q - r.arm.q) - HOLD_KD * r.arm.dq
            damping = HOLD_KD
        else:
            tau, _ = self.osc.step(r.arm.q, r.arm.dq, action.xdot, action.point)
            damping = self.osc.gains.k_qd
            if action.load is not None:
                tau = tau + self.robot.jacobian(self.robot.ft_position())[:3].T @ action.load
            self._hold_q = None
        if action is not None and action.hand is not None:
            self._hand_cmd = action.hand
        if self._hand_cmd is None or state.mode != Mode.ACTIVE:
            self._hand_cmd = HandCommand.hold(r.hand)
        if state.mode != Mode.ACTIVE:
            self._hold_q = r.arm.q.copy()
        lim = WAM7_LIMITS.torque
        tau = np.minimum(np.maximum(tau, -lim), lim)  # np.clip's result (a NaN stays NaN), cheaper
        tau.setflags(write=False)  # a frozen vector: ArmCommand takes it without a copy
        dq_ref = r.arm.dq  # the driver refreshes the velocity feedback in tau with its newest dq
        if all(map(math.isfinite, tau.tolist())):
            arm = ArmCommand.trusted(tau)  # just checked
        else:
            arm, damping, dq_ref = ArmCommand(tau=self.robot.bias()), None, None
        return CommandMsg(seq=state.seq, arm=arm, hand=self._hand_cmd, sent_wall=time.time(),
                          damping=damping, dq_ref=dq_ref)

    def _take_goal(self, state: StateMsg) -> Goal | None:
        with self._lock:
            if self._goal is None and self._pending is not None:
                self._goal, self._pending = self._pending, None
                self._goal.started_t = state.robot.t
                self.osc.reset()
        return self._goal

    def _step_servo(self, state: StateMsg) -> CommandMsg:
        """`step` for a driver that publishes every n-th period: a joint reference."""
        r = state.robot
        goal = self._take_goal(state)
        self.robot.update(r.arm.q, r.arm.dq, r.hand)
        action = self._advance(goal, state) if goal is not None else None
        q = r.arm.q
        tau_ff = _ZERO7
        ref: JointReference | None = None
        if action is not None and (action.xdot is not None or action.dq is not None):
            if action.xdot is not None:
                dq_d = self.osc.joint_velocity(q, action.xdot, action.point)
            else:
                dq_d = np.asarray(action.dq, dtype=float)
            ddq = self.osc.acceleration(dq_d)
            self._hold_q = None
            if action.load is not None and action.xdot is not None:
                tau_ff = self.robot.jacobian(self.robot.ft_position())[:3].T @ action.load
            if all(map(math.isfinite, [*dq_d.tolist(), *ddq.tolist(), *np.ravel(tau_ff).tolist()])):
                ref = JointReference(q=q, dq=np.clip(dq_d, -MAX_DQ_REF, MAX_DQ_REF),
                                     ddq=np.clip(ddq, -MAX_DDQ_REF, MAX_DDQ_REF),
                                     kp=_ZERO7, kd=self.osc.gains.k_qd)
            else:
                tau_ff = _ZERO7
        if ref is None:  # hold the latched posture (a non-finite motion holds where it is)
            if self._hold_q is None or np.abs(self._hold_q - q).max() > 0.2:  # moved (reset)
                self._hold_q = q.copy()
            ref = JointReference(q=self._hold_q, dq=_ZERO7, ddq=_ZERO7, kp=HOLD_KP, kd=HOLD_KD)
        if action is not None and action.hand is not None:
            self._hand_cmd = action.hand
        if self._hand_cmd is None or state.mode != Mode.ACTIVE:
            self._hand_cmd = HandCommand.hold(r.hand)
        if state.mode != Mode.ACTIVE:
            self._hold_q = q.copy()
        lim = WAM7_LIMITS.torque
        tau_ff = np.minimum(np.maximum(np.asarray(tau_ff, dtype=float), -lim), lim)
        tau_ff.setflags(write=False)
        return CommandMsg(seq=state.seq, arm=ArmCommand.trusted(tau_ff), hand=self._hand_cmd,
                          sent_wall=time.time(), servo=ref)

    def _advance(self, goal: Goal, state: StateMsg) -> Action | None:
        outcome: Outcome | None = None
        if goal.cancel_reason is not None:
            outcome = Outcome(False, "cancelled", goal.cancel_reason, goal.ctx.metrics_so_far())
            goal.gen.close()
        elif state.mode == Mode.IDLE and not goal.ran:
            return None  # waiting for the driver to be armed; the node arms it
        elif state.mode != Mode.ACTIVE:
            outcome = Outcome(False, "aborted", f"driver entered {state.mode.value.upper()}: {state.reason}",
                              goal.ctx.metrics_so_far())
            goal.gen.close()
        else:
            if not goal.ran:  # the goal's clock starts at its first ACTIVE tick, not at the
                goal.ran = True  # (timing-dependent) tick where it was picked up
                goal.started_t = state.robot.t
            goal.ctx.last_t = state.robot.t
            if goal.fresh_perception is not None:
                with self._lock:  # only while the primitive waits for it: never mid-motion
                    fresh, goal.fresh_perception = goal.fresh_perception, None
                if goal.ctx.look_open:
                    goal.ctx.perception = fresh
            try:
                action = goal.gen.send(state)
                if action.perceive and self.perceiver is not None:
                    with self._lock:
                        goal.looks += 1
                        goal.fresh_perception = None  # an earlier look's answer is not this one's
                    self.perceiver(goal.id, goal.looks, state.seq)
                return action
            except StopIteration as stop:
                outcome = stop.value if isinstance(stop.value, Outcome) else Outcome(True, "done")
            except Exception as exc:  # a bug in a primitive must not kill the loop
                outcome = Outcome(False, "error", f"{type(exc).__name__}: {exc}", goal.ctx.metrics_so_far())
        self._finish(goal, outcome, state)
        return None

    def abort(self, reason: str) -> None:
        """End the running goal now (e.g. the driver disappeared)."""
        with self._lock:
            goal = self._goal or self._pending
            self._pending = None
        if goal is not None:
            goal.gen.close()
            self._finish(goal, Outcome(False, "aborted", reason, goal.ctx.metrics_so_far()), self.last_state)

    def _finish(self, goal: Goal, outcome: Outcome, state: StateMsg | None) -> None:
        t_end = state.robot.t if state is not None else 0.0
        reply = {
            "ok": True,
            "goal_id": goal.id,
            "primitive": goal.name,
            "success": bool(outcome.success),
            "stage": outcome.stage,
            "reason": outcome.reason,
            "metrics": outcome.metrics,
            "duration_s": float(t_end - goal.started_t) if goal.started_t is not None else 0.0,
            "wall_s": time.monotonic() - goal.started_wall,
        }
        with self._lock:
            self._series[goal.id] = goal.ctx.series
            while len(self._series) > 20:
                self._series.pop(next(iter(self._series)))
            self._results[goal.id] = reply
            if self._goal is goal:
                self._goal = None
            if self._pending is goal:
                self._pending = None
