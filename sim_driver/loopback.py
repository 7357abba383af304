"""Run the controller's Engine against a SimDriver in one process, without
Zenoh, on the service's own path: the driver process's `DriverCore` on the
lockstep clock (its limits, strain guard, damping refresh, lifecycle and
frozen IDLE), the same messages (encoded and decoded) in the same order as the
driver and controller processes exchange them. A trial run here is the
service's trial, tick for tick (`tests/control/test_loopback.py` compares them
with the record); what it leaves out is the transport. The controller still
sees only the state message and the perceived part of the trial."""

from __future__ import annotations

from typing import Any

from hal.messages import Mode, StateMsg, decode_command, decode_state, encode_command, encode_state
from services.driver_core import CoreConfig, DriverCore
from sim_driver.driver import SimDriver


class Loopback:
    def __init__(self, driver: SimDriver, engine: Any, config: CoreConfig | None = None) -> None:
        self.driver = driver
        self.engine = engine
        if driver.lifecycle.value == "unconfigured":
            driver.configure()
        self.core = DriverCore(driver, config or CoreConfig(clock="lockstep"))
        self._state: StateMsg | None = None  # the newest state the driver "published"
        # a primitive's "look again" (the service's `perceive` key): the driver's fresh draw,
        # at the state the primitive asked at (the one the engine is stepping now)
        engine.perceiver = lambda goal_id, look, seq: engine.deliver_perception(goal_id, driver.perceive(), look)

    @property
    def seq(self) -> int:
        return self.core.seq

    def reset(self, **kwargs: Any) -> dict[str, Any]:
        """`sim/reset`: the driver IDLE (frozen, lockstep) with the new trial; the
        engine gets its perceived part, as the controller does from `perception`."""
        from control.perception import parse_perception

        trial = self.core.reset_trial(**kwargs)
        self._state = None
        self.engine.perception = parse_perception(
            {k: trial[k] for k in ("perceived", "surface", "spec", "object")})
        return trial

    def arm(self) -> dict[str, Any]:
        """The driver's `arm` request (IDLE/HOLD/FAULT -> ACTIVE)."""
        return self.core.arm()

    def hold(self, reason: str) -> dict[str, Any]:
        """The driver's `hold` request (ACTIVE -> HOLD), as a tripped limit does."""
        return self.core.hold(reason)

    # one lockstep period in its three parts, as the processes split it (the
    # benchmark `services.bench.run_in_process` times them apart)

    def publish(self) -> bytes:
        """The driver's side: the newest state, encoded."""
        if self._state is None:
            self._state = self.core.tick(None, 0.0)  # the driver publishes before any command
        return encode_state(self._state)

    def answer(self, payload: bytes) -> bytes:
        """The controller's side: decode the state, step the engine, encode the command."""
        return encode_command(self.engine.step(decode_state(payload)))

    def apply(self, command: bytes) -> None:
        """The driver's side: decode the command, apply it through the limits, step."""
        self._state = self.core.tick(decode_command(command), 0.0)

    def state(self) -> StateMsg:
        """The newest state, as the controller decodes it."""
        return decode_state(self.publish())

    def tick(self) -> None:
        """One lockstep period: the controller answers the newest state, the driver applies
        the command (through its limits) and steps."""
        self.apply(self.answer(self.publish()))

    def start(self, name: str, request: dict[str, Any] | None = None) -> str:
        """Start a goal as the controller node does (its id): the goal is picked up
        while the newest state is answered, and an IDLE driver is armed before that
        answer reaches it; then that period runs."""
        cmd = self.answer(self.publish())
        goal: str = self.engine.start(name, request or {})
        if self.core.mode != Mode.ACTIVE:
            self.core.arm()
        self.apply(cmd)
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
