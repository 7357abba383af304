"""TEST-ONLY transport faults on the driver's incoming commands (drop, delay), set by environment variables."""

from __future__ import annotations

import math
import os
import random
import threading
import time
from collections import deque
from typing import Any

import zenoh


class CommandFaults:
    """TEST-ONLY transport faults on the incoming commands, before the loop sees them.

    Off unless the environment asks for it (the supervisor passes its own
    environment to its children):

    - ``GRASP_HAL_FAULT_COMMAND_DROP=P``: drop each command with probability P (0..1);
    - ``GRASP_HAL_FAULT_COMMAND_DELAY_MS=MS``: deliver each one MS later (0..1000);
    - ``GRASP_HAL_FAULT_COMMAND_DELAY_RAMP_MS=R``: and R ms later still per second
      since the first command (a queue building up: every command comes one
      tick after the previous, each a little older);
    - ``GRASP_HAL_FAULT_SEED=N``: seed of the drops (default 0).

    Reliability tests use it to check that late commands are never applied
    and that the watchdog holds (tests/reliability, RELIABILITY.md). Never set
    it on a real robot.
    """

    def __init__(
        self, drop: float = 0.0, delay_ms: float = 0.0, seed: int = 0, ramp_ms: float = 0.0
    ) -> None:
        if not (math.isfinite(drop) and 0.0 <= drop <= 1.0):
            raise ValueError(f"GRASP_HAL_FAULT_COMMAND_DROP: expected 0..1, got {drop!r}")
        for name, v in (("DELAY_MS", delay_ms), ("DELAY_RAMP_MS", ramp_ms)):
            if not (math.isfinite(v) and 0.0 <= v <= 1000.0):
                raise ValueError(f"GRASP_HAL_FAULT_COMMAND_{name}: expected 0..1000, got {v!r}")
        self.drop, self.delay, self.ramp = drop, delay_ms / 1e3, ramp_ms / 1e3
        self._t0: float | None = None
        self.rng = random.Random(seed)
        self.seen = self.dropped = self.delayed = 0
        self._queue: deque[tuple[float, bytes]] = deque()
        self._ready = threading.Condition()

    @classmethod
    def from_env(cls, env: Any = None) -> CommandFaults | None:
        env = os.environ if env is None else env
        drop = env.get("GRASP_HAL_FAULT_COMMAND_DROP", "")
        delay = env.get("GRASP_HAL_FAULT_COMMAND_DELAY_MS", "")
        ramp = env.get("GRASP_HAL_FAULT_COMMAND_DELAY_RAMP_MS", "")
        if not drop and not delay and not ramp:
            return None
        seed = int(env.get("GRASP_HAL_FAULT_SEED", "0"))
        return cls(float(drop or 0), float(delay or 0), seed, float(ramp or 0))

    def describe(self) -> str:
        return (
            f"drop {self.drop:g}, delay {self.delay * 1e3:g} ms"
            + (f" + {self.ramp * 1e3:g} ms/s" if self.ramp else "")
        )

    def _delay_now(self, now: float) -> float:
        if self._t0 is None:
            self._t0 = now
        return self.delay + self.ramp * (now - self._t0)

    def status(self) -> dict[str, Any]:
        return {
            "drop": self.drop,
            "delay_ms": self.delay * 1e3,
            "ramp_ms_per_s": self.ramp * 1e3,
            "delay_now_ms": 0.0 if self._t0 is None else self._delay_now(time.monotonic()) * 1e3,
            "seen": self.seen,
            "dropped": self.dropped,
            "delayed": self.delayed,
        }

    def wrap(self, deliver: Any) -> Any:
        late = self.delay > 0 or self.ramp > 0
        if late:
            threading.Thread(target=self._deliver_late, args=(deliver,), daemon=True).start()

        def on_sample(sample: zenoh.Sample) -> None:
            self.seen += 1
            if self.drop and self.rng.random() < self.drop:
                self.dropped += 1
                return
            raw = sample.payload.to_bytes()
            if not late:
                deliver(raw)
                return
            now = time.monotonic()
            with self._ready:
                self._queue.append((now + self._delay_now(now), raw))
                self._ready.notify()

        return on_sample

    def _deliver_late(self, deliver: Any) -> None:
        while True:
            with self._ready:
                while not self._queue:
                    self._ready.wait()
                due, raw = self._queue[0]
                wait = due - time.monotonic()
                if wait > 0:
                    self._ready.wait(wait)
                    continue
                self._queue.popleft()
            self.delayed += 1
            deliver(raw)
