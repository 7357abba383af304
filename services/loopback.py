"""Run the controller's Engine against a SimDriver in one process, without
Zenoh, on the service's own path: the driver process's `DriverCore` on the
lockstep clock (its limits, strain guard, damping refresh, lifecycle, frozen
IDLE and modelled command latency), the same messages (encoded and decoded) in
the same order as the driver and controller processes exchange them. A trial
run here is the service's trial, tick for tick
(`tests/services/test_loopback_matches_service.py`); what it leaves out is the
transport. The controller still sees only the state message and the perceived
part of the trial.

With a command latency of L periods the two sides are pipelined as in the
processes: the engine answers the states in order, the core applies each command
L periods after its state (`services.latency`), and a primitive's "look again",
asked at state a, is taken when the core first needs a's command (the controller
sends that command only once the look is answered)."""

from __future__ import annotations

from collections import deque
from typing import Any

from grasp_hal.hal.messages import Mode, StateMsg, decode_command, decode_state, encode_command, encode_state
from grasp_hal.runtime.core_config import CoreConfig, CoreSettings
from grasp_hal.runtime.driver_core import DriverCore
from grasp_hal.runtime.latency import DEFAULT_COMMAND_LATENCY
from grasp_hal.runtime.safety import SafetyLimits
from grasp_hal.sim_driver.driver import SimDriver


def core_config(control_period: float = 0.002, command_latency: float = DEFAULT_COMMAND_LATENCY,
                latency_jitter: float = 0.0, controller_rate: float | None = None,
                watchdog: float | None = None) -> CoreConfig:
    """The lockstep driver core of a stack launched with these timing options, as the
    driver node builds it (the watchdog, unset, the default for the controller's rate)."""
    settings = CoreSettings(clock="lockstep", watchdog=watchdog, controller_rate=controller_rate)
    return settings.core_config(control_period, SafetyLimits(), command_latency, latency_jitter)


class Loopback:
    def __init__(self, driver: SimDriver, engine: Any, config: CoreConfig | None = None) -> None:
        self.driver = driver
        self.engine = engine
        if driver.lifecycle.value == "unconfigured":
            driver.configure()
        self.core = DriverCore(
            driver, config or core_config(driver.control_period))
        self._state: StateMsg | None = None  # the newest state the driver "published"
        self._payload = b""  # ... encoded
        self._unanswered: deque[bytes] = deque()  # published, not yet answered by the engine
        self._look: tuple[str, int, int] | None = None  # (goal, look, state) asked, not yet taken
        self._withheld: bytes | None = None  # the command of that state, sent once it is taken
        engine.perceiver = self._ask_look

    @property
    def seq(self) -> int:
        return self.core.seq

    def _ask_look(self, goal_id: str, look: int, seq: int) -> None:
        self._look = (goal_id, look, seq)

    def reset(self, **kwargs: Any) -> dict[str, Any]:
        """`sim/reset`: the driver IDLE (frozen, lockstep) with the new trial; the
        engine gets its perceived part, as the controller does from `perception`."""
        from grasp_hal.control.perception import parse_perception

        trial = self.core.reset_trial(**kwargs)
        self._state = None
        self._unanswered.clear()
        self._look = self._withheld = None
        self.engine.perception = parse_perception(
            {k: trial[k] for k in ("perceived", "surface", "spec", "object")})
        return trial

    def arm(self) -> dict[str, Any]:
        """The driver's `arm` request (IDLE/HOLD/FAULT -> ACTIVE)."""
        return self.core.arm()

    def hold(self, reason: str) -> dict[str, Any]:
        """The driver's `hold` request (ACTIVE -> HOLD), as a tripped limit does."""
        return self.core.hold(reason)

    # one lockstep period in its parts, as the processes split it (the benchmark
    # `services.bench.run_in_process` times the controller's side apart)

    def _publish_new(self, state: StateMsg) -> None:
        """A state of the driver's; published (to be answered) if the controller gets it."""
        if self.core.publishes(state.seq):
            self._state = state
            self._payload = encode_state(state)
            self._unanswered.append(self._payload)

    def publish(self) -> bytes:
        """The driver's side: the newest state published, encoded."""
        while self._state is None:  # the driver publishes before any command (frozen while IDLE)
            self._publish_new(self.core.tick(None, 0.0))
        return self._payload

    def answer(self, payload: bytes) -> bytes:
        """The controller's side: decode the state, step the engine, encode the command."""
        return encode_command(self.engine.step(decode_state(payload)))

    def apply(self, commands: list[bytes]) -> None:
        """The driver's side: take the commands sent, apply the due one through the
        limits, step, publish."""
        self._publish_new(self.core.tick([decode_command(c) for c in commands], 0.0))

    def _answer_pending(self) -> list[bytes]:
        """The controller's side: answer the published states in order, as they come,
        unless a look blocks it; take a look whose state has come. Returns the commands
        sent, oldest first."""
        sent: list[bytes] = []
        core = self.core
        while True:
            if self._look is not None:
                goal_id, look, at = self._look
                if core.seq < at + core.delays.delay(at) and core.mode == Mode.ACTIVE:
                    return sent  # the controller waits for the look; the driver steps on
                self._look = None
                self.engine.deliver_perception(goal_id, self.driver.perceive(), look)
                if self._withheld is not None:
                    sent.append(self._withheld)
                    self._withheld = None
            if not self._unanswered:
                return sent
            cmd = self.answer(self._unanswered.popleft())
            if self._look is not None and self._withheld is None:
                self._withheld = cmd  # sent after the look's answer
            else:
                sent.append(cmd)

    def state(self) -> StateMsg:
        """The newest state, as the controller decodes it."""
        return decode_state(self.publish())

    def tick(self) -> None:
        """One lockstep period: the controller answers the states up to the one the next
        period needs, the driver applies the due command (through its limits) and steps."""
        self.publish()
        self.apply(self._answer_pending())

    def start(self, name: str, request: dict[str, Any] | None = None) -> str:
        """Start a goal as the controller node does (its id): the goal is picked up
        while the newest state is answered, and an IDLE driver is armed before that
        answer reaches it; then that period runs."""
        self.publish()
        sent = []
        while self._unanswered:
            sent.append(self.answer(self._unanswered.popleft()))
        goal: str = self.engine.start(name, request or {})
        if self.core.mode != Mode.ACTIVE:
            self.core.arm()
        self.apply(sent)
        return goal

    def run(self, name: str, request: dict[str, Any] | None = None, max_s: float = 120.0) -> dict[str, Any]:
        """Run a goal to its end (`start`, then a period at a time), or cancel it after `max_s`."""
        goal = self.start(name, request)
        t_end = self.driver.time() + max_s
        while self.driver.time() < t_end:
            res = self.engine.result(goal)
            if res is not None:
                return res
            self.tick()
        self.engine.cancel("loopback timeout")
        for _ in range(3):
            self.tick()
        return self.engine.result(goal) or {"success": False, "reason": "timeout"}
