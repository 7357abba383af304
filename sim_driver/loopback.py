"""Run the controller's Engine against a SimDriver in one process, without
Zenoh: the same messages (encoded and decoded) the service exchanges, for
tests and quick experiments. The controller still sees only the state message
and the perceived part of the trial."""

from __future__ import annotations

from typing import Any

from hal.hand import HandCommand
from hal.messages import Mode, StateMsg, decode_command, decode_state, encode_command, encode_state
from sim_driver.driver import SimDriver


class Loopback:
    def __init__(self, driver: SimDriver, engine: Any) -> None:
        self.driver = driver
        self.engine = engine
        self.seq = 0
        self._sent_hand: HandCommand | None = None
        if driver.lifecycle.value == "unconfigured":
            driver.configure()
        # a primitive's "look again" (the service's `perceive` key): the driver's fresh draw,
        # at the state the primitive asked at (the one the engine is stepping now)
        engine.perceiver = lambda goal_id, look, seq: engine.deliver_perception(goal_id, driver.perceive(), look)

    def reset(self, **kwargs: Any) -> dict[str, Any]:
        from control.perception import parse_perception

        trial = self.driver.reset_trial(**kwargs)  # it deactivates the driver first
        self._sent_hand = None
        self.engine.perception = parse_perception(
            {k: trial[k] for k in ("perceived", "surface", "spec", "object")})
        return trial

    def state(self) -> StateMsg:
        mode = Mode.ACTIVE if self.driver.lifecycle.value == "active" else Mode.IDLE
        return decode_state(encode_state(StateMsg(self.seq, mode, self.driver.read())))

    def tick(self) -> None:
        cmd = decode_command(encode_command(self.engine.step(self.state())))
        if self.driver.lifecycle.value == "active":
            self.driver.arm.command_torque(cmd.arm)
            if not cmd.hand.same_as(self._sent_hand):
                # as the service's driver (DriverCore._send_hand): a hand command the hand
                # already has is not sent again. Sending it again restarts a stalled
                # finger's move (a new move command to a puck), which the service never
                # does: in-process trials then differed from the service's
                self.driver.hand.command(cmd.hand)
                self._sent_hand = cmd.hand
        else:
            self._sent_hand = None  # activation restarts the hand from the measured state
        self.driver.cycle()
        self.seq += 1

    def run(self, name: str, request: dict[str, Any] | None = None, max_s: float = 120.0) -> dict[str, Any]:
        if self.driver.lifecycle.value != "active":
            self.driver.activate()
            self._sent_hand = None
        self.tick()
        goal = self.engine.start(name, request or {})
        t_end = self.driver.time() + max_s
        while self.driver.time() < t_end:
            self.tick()
            res = self.engine.result(goal)
            if res is not None:
                return res
        self.engine.cancel("loopback timeout")
        for _ in range(3):
            self.tick()
        return self.engine.result(goal) or {"success": False, "reason": "timeout"}

