"""The simulated command latency: when a command acts on the simulated robot.

A real loop never applies a command at the instant of the state it answers:
the state crosses to the controller, the command crosses back, and the arm has
moved on meanwhile. The simulation models it as whole control periods: the
command answering state ``k`` acts from period ``k + ticks`` on, and with
probability ``jitter`` one period later still (a late command at the tail of
the real loop's latency). The draws come from the trial's seed, one per period
of simulated time (not per state: a frozen lockstep robot publishes states that
no command acts on, as many as the wall clock allows), so a lockstep trial stays
the same trial. The real robot's
latency is real and not modelled: its drivers run with ``ticks = 0``.
"""

from __future__ import annotations

import math

import numpy as np

#: The sim's default latency [s]: one WAM period. Measured by `grasp-hal bench loop
#: --rate 500` on the realtime clock, the state -> command latency stays under one
#: period at p99 and the command then acts from the next tick on: one period, rounded up.
DEFAULT_COMMAND_LATENCY = 0.002
#: Draws made at a time (each period's draw is the next number of the trial's stream).
_CHUNK = 4096
#: Domain tag of the jitter stream beside the trial's other draws (object, perception).
_STREAM = 0x6C6174


def latency_ticks(latency: float, period: float) -> int:
    """`latency` [s] in whole control periods, rounded up (with a millionth of a period of
    float slack: 0.002 / 0.002 is one period, not two)."""
    return max(0, math.ceil(latency / period - 1e-6))


class CommandDelays:
    """How many periods after its state each command acts (``delay(seq)``).

    Attributes:
        ticks: the modelled latency in whole periods.
        jitter: probability of one period more for a command, in [0, 1).
    """

    def __init__(self, ticks: int, jitter: float = 0.0) -> None:
        if ticks < 0:
            raise ValueError(f"command latency: {ticks} periods, expected >= 0")
        if not 0.0 <= jitter < 1.0:
            raise ValueError(f"latency_jitter: {jitter!r}, expected a probability in [0, 1)")
        self.ticks = int(ticks)
        self.jitter = float(jitter)
        self._period: dict[int, int] = {}
        self.reseed(0)

    def reseed(self, seed: int) -> None:
        """A new trial: the command answering the state of simulated period ``i`` takes
        draw ``i`` of the stream of `seed`."""
        self._rng = np.random.default_rng([int(seed), _STREAM])
        self._late = np.zeros(0, dtype=bool)
        self._period.clear()

    def stamp(self, seq: int, period: int) -> None:
        """State `seq` was taken in simulated period `period` (a whole number since the trial's
        time origin); the draws are indexed by it."""
        if self.jitter:
            self._period[seq] = period
            if len(self._period) > 256:
                del self._period[next(iter(self._period))]

    def delay(self, seq: int) -> int:
        """Periods between state `seq` and the first period its command acts in."""
        if self.jitter == 0.0:
            return self.ticks
        i = self._period.get(seq, -1)
        if i < 0:
            return self.ticks
        while i >= len(self._late):
            self._late = np.concatenate([self._late, self._rng.random(_CHUNK) < self.jitter])
        return self.ticks + int(self._late[i])

    def due(self, seq: int, now_seq: int) -> bool:
        """Whether the command answering state `seq` acts in the period after state `now_seq`."""
        return seq + self.delay(seq) <= now_seq

    def needed(self, now_seq: int, every: int = 1, phase: int = 0) -> int:
        """The state whose command the period after state `now_seq` applies: the newest due
        of the states published (every `every`-th seq from `phase` on)."""
        k = now_seq - self.ticks
        k -= (k - phase) % every
        return k if self.due(k, now_seq) else k - every
