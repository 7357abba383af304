"""The driver node's lifecycle and enforcement, without any transport.

`DriverCore.tick(commands, now)` is one control period: watchdog, apply the
newest command that is due (clamped and guarded), `driver.cycle()`, read, check
the limits, and return the state message to publish. With a simulated command
latency (`services.latency`) a command received early waits in the inbox until
the period it is modelled to act in. Requests (arm, hold, e-stop,
reset) are methods called from the same thread as `tick`.

Wire modes: IDLE -arm-> ACTIVE -> HOLD / ESTOP / FAULT; every way out of
HOLD, FAULT and ESTOP is an explicit re-arm (ESTOP needs a release first).
After an arm the HAL driver stays inactive (the sim's brake, the WAM's
gravity hold) until the first command answering a state of the armed period
arrives: a stale command is never replayed. Its configuration: `runtime.core_config`.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from grasp_hal.hal.arm import WAM7_KD, WAM7_KP, ArmCommand
from grasp_hal.hal.driver import Driver, Lifecycle, RobotState
from grasp_hal.hal.errors import HalError
from grasp_hal.hal.hand import HandCommand
from grasp_hal.hal.messages import MAX_DQ_REF, CommandMsg, JointReference, Mode, StateMsg
from grasp_hal.runtime.core_config import FIRST_COMMAND_TIMEOUT, CoreConfig
from grasp_hal.runtime.errors import RequestError
from grasp_hal.runtime.joint_servo import JointServo
from grasp_hal.runtime.latency import CommandDelays
from grasp_hal.runtime.safety import (
    arm_violation,
    clamp_torque,
    force_violation,
    guard_hand,
)

log = logging.getLogger(__name__)


@dataclass
class Counters:
    ticks: int = 0
    applied: int = 0
    missed: int = 0  # ACTIVE ticks without a fresh command
    clamped: int = 0
    stale: int = 0  # commands older than the arm tick, ignored
    nonfinite: int = 0
    faults: int = 0
    too_old: int = 0  # commands answering a state older than the watchdog, never applied
    max_age: int = 0  # oldest state an applied command answered [ticks before the newest]


class DriverCore:
    """Owns one configured HAL driver; not thread-safe (one loop thread)."""

    def __init__(self, driver: Driver, config: CoreConfig) -> None:
        self.driver = driver
        self.config = config
        self.mode = Mode.IDLE
        self.reason = ""
        self.note = ""  # per-tick note while ACTIVE (strain guard)
        self.seq = -1  # seq of the last state built
        self.arm_seq = 0  # commands answering an earlier state are stale
        self.cmd_seq = -1  # seq of the last command applied
        self.count = Counters()
        self.last_robot: RobotState | None = None
        self._last_hand: HandCommand | None = None  # the controller's, before the guard
        # the last applied arm command's (clamped torque, damping, dq_ref), refreshed every tick
        self._last_arm: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._sent_hand: HandCommand | None = None  # what the hand was last sent
        self._fresh_at = 0.0  # when the last fresh command was applied (or the arm)
        self._ticks_without = 0
        self._old_seq = -1  # the last too-old command counted
        self.delays = CommandDelays(config.latency_ticks, config.latency_jitter)
        self._inbox: list[CommandMsg] = []  # received, not yet due (ascending seq)
        self.trial: dict[str, Any] | None = None
        #: tracks the joint references of servo commands (the robot's own model, no world)
        self.servo = JointServo(config.control_period, config.extrapolation)
        self.holding = False  # HOLD by the joint servo, the HAL driver still active
        self.every = config.state_every
        self.last_robot = driver.read()

    # ------------------------------------------------------------ requests

    def arm(self, release: bool = False, now: float = 0.0) -> dict[str, Any]:
        """Re-arm: IDLE/HOLD/FAULT -> ACTIVE; ESTOP only with `release`."""
        if self.mode == Mode.ESTOP and not release:
            raise RequestError(
                "estop",
                f"e-stop latched ({self.reason}); release it first: "
                'arm with {"release": true} or estop with {"release": true}',
            )
        if self.mode == Mode.ACTIVE:
            return {"mode": self.mode.value, "armed_at": self.arm_seq, "note": "already active"}
        try:
            robot = self.driver.read()
        except (HalError, ValueError) as exc:
            raise RequestError("fault", f"cannot arm: the devices do not read ({exc})") from None
        why = arm_violation(robot, self.config.limits) or force_violation(robot, self.config.limits)
        if why:
            raise RequestError("unsafe", f"cannot arm: {why}")
        self.last_robot = robot
        if not self.holding:
            self.driver.deactivate()  # the HAL driver activates on the first fresh command
        # else the hold servo carries the arm until the first fresh command replaces it
        self.mode, self.reason, self.note = Mode.ACTIVE, "", ""
        self.arm_seq = self.seq + 1  # the first state of the armed period
        self._fresh_at = now
        self._ticks_without = 0
        self._last_hand = None
        self._last_arm = None
        if not self.holding:
            self.servo.clear()
        self.holding = False
        self._inbox.clear()
        return {"mode": self.mode.value, "armed_at": self.arm_seq}

    def hold(self, reason: str) -> dict[str, Any]:
        if self.mode == Mode.ACTIVE:
            self._enter(Mode.HOLD, reason)
        return {"mode": self.mode.value, "reason": self.reason}

    def estop(self, reason: str) -> dict[str, Any]:
        if self.mode != Mode.ESTOP:
            self._enter(Mode.ESTOP, reason)
        return {"mode": self.mode.value, "reason": self.reason}

    def release(self) -> dict[str, Any]:
        """ESTOP -> IDLE (a re-arm is still needed to move)."""
        if self.mode == Mode.ESTOP:
            self._enter(Mode.IDLE, "e-stop released")
        return {"mode": self.mode.value, "reason": self.reason}

    def fault(self, reason: str) -> None:
        self.count.faults += 1
        if self.mode != Mode.ESTOP:
            self._enter(Mode.FAULT, reason)

    def reset_trial(self, **kwargs: Any) -> dict[str, Any]:
        """Sim only: robot to READY, object placed; the driver goes IDLE.

        A refused request (unknown object, bad perception error) changes nothing."""
        fn = getattr(self.driver, "reset_trial", None)
        if fn is None:
            raise RequestError(
                "unsupported", f"reset: the {type(self.driver).__name__} has no trials (sim only)"
            )
        if self.mode == Mode.ESTOP:
            raise RequestError(
                "estop", f"reset refused: e-stop latched ({self.reason}); release it first"
            )
        try:
            trial = fn(**kwargs)
        except (ValueError, TypeError, HalError) as exc:
            raise RequestError("bad_request", f"reset: {exc}") from None
        self._enter(Mode.IDLE, "")
        self.trial = trial
        self.delays.reseed(int(trial.get("seed", kwargs.get("seed", 0)) or 0))
        try:
            self.last_robot = self.driver.read()
        except (HalError, ValueError) as exc:  # e.g. a sensor fault outlasting the reset
            self.fault(f"read failed: {type(exc).__name__}: {exc}")
            raise RequestError(
                "fault", f"reset done, but the devices do not read ({exc}): FAULT until they do"
            ) from None
        return trial

    def _enter(self, mode: Mode, reason: str) -> None:
        if mode != Mode.ACTIVE and not (mode == Mode.HOLD and (self.holding or self._start_hold())):
            self._stop_hold()
            try:
                self.driver.deactivate()  # latches the hold at the measured position
            except Exception as exc:
                log.error("deactivate failed: %s", exc)
        if mode != self.mode or reason:
            # a normal shutdown's hold, a reset or an arm is news, not a warning
            asked = mode in (Mode.IDLE, Mode.ACTIVE) or reason.endswith("supervisor stopping")
            log.log(
                logging.INFO if asked else logging.WARNING,
                "mode %s -> %s%s", self.mode.value, mode.value, f" ({reason})" if reason else "",
            )
        self.mode, self.reason, self.note = mode, reason, ""

    def _start_hold(self) -> bool:
        """HOLD by the joint servo at the posture measured now, the hand held where it
        is; False (the HAL driver's own hold then) when it is off or the HAL driver is
        not active."""
        r = self.last_robot
        if not self.config.hold_servo or r is None or self.driver.lifecycle is not Lifecycle.ACTIVE:
            return False
        lim = self.config.limits
        zero = np.zeros(7)
        kp = np.minimum(WAM7_KP, lim.max_stiffness)
        # critically damped on the model's joint inertias at this posture, so an arm
        # caught moving stops with the least overshoot (the WAM's idle PD is underdamped)
        model = self.servo.model
        model.update(r.arm.q, r.arm.dq, r.hand)
        kd = np.minimum(np.maximum(2.0 * np.sqrt(kp * np.diag(model.mass_matrix())), WAM7_KD), lim.max_damping)
        ref = JointReference(q=np.array(r.arm.q), dq=zero, ddq=zero, kp=kp, kd=kd)
        self.servo.set(ref, zero, self.seq)
        self.holding = True
        self._last_hand = None
        try:
            self._send_hand(HandCommand.hold(r.hand))
        except Exception as exc:
            log.error("hold: the hand did not take its hold: %s", exc)
        return True

    def _stop_hold(self) -> None:
        self.servo.clear()
        self.holding = False

    def _hold_tick(self) -> None:
        """One period of the hold servo; past a limit, the HAL driver's own hold."""
        r = self.last_robot
        why = None if r is None else arm_violation(r, self.config.limits)
        if why is None:
            try:
                self.driver.arm.command_torque(ArmCommand.trusted(self._servo_torque()[0]))
                return
            except Exception as exc:
                why = f"command failed: {type(exc).__name__}: {exc}"
        log.warning("hold servo stopped (%s): the driver's own hold", why)
        self._stop_hold()
        self.note = f"hold servo stopped: {why}"
        try:
            self.driver.deactivate()
        except Exception as exc:
            log.error("deactivate failed: %s", exc)

    # ---------------------------------------------------------------- tick

    def needed_seq(self) -> int:
        """The state whose command the next period applies (lockstep waits for it)."""
        return self.delays.needed(self.seq, self.every, self.arm_seq)

    def publishes(self, seq: int) -> bool:
        """Whether state `seq` goes to the controller: every `state_every`-th one counted
        from the last arm (whose first state is one), so that a trial does not depend on
        how many frozen IDLE periods passed before it."""
        return (seq - self.arm_seq) % self.every == 0

    def receive(self, cmds: CommandMsg | Sequence[CommandMsg] | None) -> None:
        """Take commands into the inbox, in seq order; one answering a state before the
        arm is stale, one no newer than the command applied is dropped, and a second
        one for a state replaces the first."""
        if cmds is None:
            return
        inbox = self._inbox
        for cmd in (cmds,) if isinstance(cmds, CommandMsg) else cmds:
            if cmd.seq <= self.cmd_seq:
                continue
            if cmd.seq < self.arm_seq:
                self.count.stale += 1  # answers a state from before the arm: never applied
                continue
            if not inbox or cmd.seq > inbox[-1].seq:
                inbox.append(cmd)
                continue
            i = len(inbox) - 1
            while i >= 0 and inbox[i].seq > cmd.seq:
                i -= 1
            if i >= 0 and inbox[i].seq == cmd.seq:
                inbox[i] = cmd
            else:
                inbox.insert(i + 1, cmd)
        if len(inbox) > 64:  # not ACTIVE for a while: keep the newest only
            del inbox[:-64]

    def holds(self, seq: int) -> bool:
        """Whether a command answering state `seq` waits in the inbox."""
        return any(c.seq == seq for c in self._inbox)

    def _due(self) -> CommandMsg | None:
        """The newest command due this period, taken from the inbox with the older ones
        (superseded); None when none is due (the last one applied is held)."""
        inbox, i = self._inbox, len(self._inbox) - 1
        while i >= 0 and not self.delays.due(inbox[i].seq, self.seq):
            i -= 1
        if i < 0:
            return None
        cmd = inbox[i]
        del inbox[: i + 1]
        return cmd

    def tick(self, cmds: CommandMsg | Sequence[CommandMsg] | None, now: float) -> StateMsg:
        """One control period; `cmds` are the commands received since the last tick
        (or the newest one, or None)."""
        self.count.ticks += 1
        self.receive(cmds)
        if self.mode == Mode.ACTIVE:
            self._apply(self._due(), now)
        else:
            self._inbox.clear()
            if self.holding:
                self._hold_tick()
        # lockstep: simulated time moves only with the controller; an IDLE robot
        # (after a reset, before the goal arms it) waits frozen, so a trial's
        # outcome does not depend on how long the request took to arrive
        frozen = (self.config.clock == "lockstep" and self.mode == Mode.IDLE
                  and hasattr(self.driver, "reset_trial"))  # a real bus never pauses
        try:
            if not frozen:
                self.driver.cycle()
        except Exception as exc:
            self.fault(f"cycle failed: {type(exc).__name__}: {exc}")
        try:
            robot = self.driver.read()
            self.last_robot = robot
        except Exception as exc:
            if self.mode != Mode.FAULT:
                self.fault(f"read failed: {type(exc).__name__}: {exc}")
            robot = self.last_robot  # type: ignore[assignment]
        else:
            if self.mode == Mode.ACTIVE:
                why = arm_violation(robot, self.config.limits) or force_violation(
                    robot, self.config.limits
                )
                if why:
                    self._enter(Mode.HOLD, why)
        self.seq += 1
        self.delays.stamp(self.seq, round(robot.t / self.config.control_period))
        reason = self.reason if self.mode != Mode.ACTIVE else self.note
        return StateMsg(
            seq=self.seq,
            mode=self.mode,
            robot=robot,
            reason=reason,
            cmd_seq=self.cmd_seq,
            missed=self.count.missed,
            clamped=self.count.clamped,
            period=self.config.control_period,
            every=self.every,
        )

    def _apply(self, cmd: CommandMsg | None, now: float) -> None:
        fresh = cmd is not None and cmd.seq > self.cmd_seq and cmd.seq >= self.arm_seq
        age = 0 if cmd is None else self.seq - cmd.seq  # ticks since the state it answers
        if fresh and age > self.config.watchdog_ticks:
            # computed for a robot older than the watchdog (a delayed or replayed
            # message): never applied; the watchdog holds if nothing newer comes
            assert cmd is not None
            if cmd.seq != self._old_seq:
                self.count.too_old += 1
                self._old_seq = cmd.seq
            fresh = False
        tau = None
        if fresh:
            assert cmd is not None
            tau, clamped = clamp_torque(cmd.arm.tau, self.config.limits)
            if tau is None:
                self.count.nonfinite += 1
                fresh = False
            elif clamped:
                self.count.clamped += 1
        if not fresh:
            # between two states the controller answers, the held command carries the arm:
            # a tick is missed only when the command it needs is not there
            if self.every == 1 or self.cmd_seq < self.needed_seq() >= self.arm_seq:
                self.count.missed += 1
            self._ticks_without += 1
            if self._watchdog_expired(now):
                ms = (
                    (now - self._fresh_at) * 1e3
                    if self.config.clock == "realtime"
                    else self._ticks_without * self.config.control_period * 1e3
                )
                self._enter(Mode.HOLD, f"watchdog: no command for {ms:.0f} ms")
                return
            self._refresh_arm()
            self._guard_hand_only()
            return
        assert cmd is not None and tau is not None
        held = None  # (clamped torque, damping, dq_ref) for the ticks until the next one
        servo = cmd.servo
        if servo is not None:
            tau, over = self._servo_start(cmd, tau)
            if over and not clamped:
                self.count.clamped += 1
        elif cmd.damping is not None and cmd.dq_ref is not None:
            # the decoder refused kd < 0 and |dq| > MAX_DQ_REF; a command built in this
            # process is held to the same here
            kd = np.clip(cmd.damping, 0.0, self.config.limits.max_damping)
            held = (tau, kd, np.clip(cmd.dq_ref, -MAX_DQ_REF, MAX_DQ_REF))
            tau, over = self._damped(*held)
            if not clamped and (over or (kd != cmd.damping).any()):
                self.count.clamped += 1
        self._fresh_at, self._ticks_without = now, 0
        try:
            if self.driver.lifecycle is not Lifecycle.ACTIVE:
                self.driver.activate()  # the devices restart from the measured state
                self._sent_hand = None
            self.driver.arm.command_torque(ArmCommand.trusted(tau))  # clamp_torque checked it
            self._last_arm = held  # clamp_torque's and np.clip's arrays: not the sender's
            if servo is None:
                self.servo.clear()
            self._last_hand = cmd.hand
            self._command_hand(cmd.hand)
            if cmd.extra.get("tare") is True:
                self.driver.ft.tare()
        except Exception as exc:
            self.fault(f"command failed: {type(exc).__name__}: {exc}")
            return
        self.cmd_seq = cmd.seq
        self.count.applied += 1
        self.count.max_age = max(self.count.max_age, age)

    def _damped(self, tau: np.ndarray, kd: np.ndarray, dq_ref: np.ndarray) -> tuple[np.ndarray, bool]:
        """`tau` with its velocity feedback taken at the newest measured velocity:
        ``tau + kd (dq_ref - dq_now)``, clamped, and whether the clamp cut it (with a
        fresh lockstep command the two velocities are the same numbers and `tau`
        comes back unchanged)."""
        r = self.last_robot
        assert r is not None
        out, clamped = clamp_torque(tau + kd * (dq_ref - r.arm.dq), self.config.limits)
        return (tau, False) if out is None else (out, clamped)

    def _servo_start(self, cmd: CommandMsg, tau_ff: np.ndarray) -> tuple[np.ndarray, bool]:
        """A servo command: its reference (gains clamped to the limits) and feedforward
        `tau_ff` (clamped) set, and this period's torque; whether a clamp cut anything."""
        ref = cmd.servo
        assert ref is not None
        lim = self.config.limits
        kp = np.minimum(ref.kp, lim.max_stiffness)
        kd = np.minimum(ref.kd, lim.max_damping)
        over = bool((kp != ref.kp).any() or (kd != ref.kd).any())
        if over:
            ref = type(ref)(q=ref.q, dq=ref.dq, ddq=ref.ddq, kp=kp, kd=kd)
        self.servo.set(ref, tau_ff, cmd.seq)
        tau, cut = self._servo_torque()
        return tau, over or cut

    def _servo_torque(self) -> tuple[np.ndarray, bool]:
        """The joint servo's torque for the next period, clamped; whether the clamp cut it
        (a non-finite torque, from a model fed a broken state, is gravity compensation)."""
        r = self.last_robot
        assert r is not None
        tau, clamped = clamp_torque(self.servo.torque(r, self.seq), self.config.limits)
        if tau is None:
            self.count.nonfinite += 1
            tau, clamped = clamp_torque(self.servo.model.gravity(r.arm.q, r.hand), self.config.limits)
        assert tau is not None
        return tau, clamped

    def _refresh_arm(self) -> None:
        """Between fresh commands: the joint servo's torque, or the held torque with its
        damping refreshed."""
        if self.driver.lifecycle is not Lifecycle.ACTIVE:
            return
        if self.servo.active:
            tau = self._servo_torque()[0]
        elif self._last_arm is not None:
            tau = self._damped(*self._last_arm)[0]
        else:
            return
        try:
            self.driver.arm.command_torque(ArmCommand.trusted(tau))
        except Exception as exc:
            self.fault(f"command failed: {type(exc).__name__}: {exc}")

    def _watchdog_expired(self, now: float) -> bool:
        if self.config.clock == "lockstep":
            return self._ticks_without > self.config.watchdog_ticks
        if self.cmd_seq < self.arm_seq:  # no command since the arm yet
            return now - self._fresh_at > max(self.config.watchdog, FIRST_COMMAND_TIMEOUT)
        return now - self._fresh_at > self.config.watchdog

    def _command_hand(self, hand_cmd: HandCommand) -> None:
        r = self.last_robot
        assert r is not None
        guarded, self.note = guard_hand(hand_cmd, r.hand, r.strain, self.config.limits)
        self._send_hand(guarded)

    def _guard_hand_only(self) -> None:
        """Between fresh commands the strain guard still applies every tick."""
        if self._last_hand is None or self.driver.lifecycle is not Lifecycle.ACTIVE:
            return
        try:
            self._command_hand(self._last_hand)
        except Exception as exc:
            self.fault(f"command failed: {type(exc).__name__}: {exc}")

    def _send_hand(self, cmd: HandCommand) -> None:
        """Send to the hand unless it is what the hand already has (saves a bus
        round trip on the real hand, and time on every tick)."""
        if cmd.same_as(self._sent_hand):
            return
        self.driver.hand.command(cmd)
        self._sent_hand = cmd

    # ------------------------------------------------------------ reporting

    def status(self) -> dict[str, Any]:
        c = self.count
        return {
            "mode": self.mode.value,
            "reason": self.reason,
            "note": self.note,
            "seq": self.seq,
            "cmd_seq": self.cmd_seq,
            "armed_at": self.arm_seq,
            "lifecycle": self.driver.lifecycle.value,
            "clock": self.config.clock,
            "control_period": self.config.control_period,
            "watchdog": self.config.watchdog,
            "command_latency": self.config.command_latency,
            "latency_ticks": self.config.latency_ticks,
            "latency_jitter": self.config.latency_jitter,
            "state_every": self.every,
            "controller_period": self.every * self.config.control_period,
            "servo_extrapolation": self.config.extrapolation,
            "holding": self.holding,
            "hold_servo": self.config.hold_servo,
            "limits": self.config.limits.as_dict(),
            "ticks": c.ticks,
            "applied": c.applied,
            "missed": c.missed,
            "clamped": c.clamped,
            "stale": c.stale,
            "nonfinite": c.nonfinite,
            "faults": c.faults,
            "too_old": c.too_old,
            "max_age_ticks": c.max_age,
            "q": None if self.last_robot is None else np.asarray(self.last_robot.arm.q).tolist(),
        }
