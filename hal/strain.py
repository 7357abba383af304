"""Fingertip strain gauges of the BH8-280: raw 12-bit counts, one per finger."""

from __future__ import annotations

import abc
from dataclasses import dataclass

from ._values import trusted

RAW_MIN = 0
RAW_MAX = 4095
#: An unloaded gauge reads near mid-range (OWD subtracts 2048).
RAW_UNLOADED = 2048
#: Range outside which libbarrett's self-protection demo backs a finger off.
RAW_SAFE_RANGE = (1000, 2800)
#: The paper's contact threshold: a change of 50 counts from the reference.
CONTACT_THRESHOLD = 50
#: The grasp's strain limit: a change of this many counts from the landed reference
#: (about 0.8 N m at the distal joint) fails the grasp; the one figure the primitives,
#: the demo and the evaluation's breach count take.
STRAIN_LIMIT = 1500.0


@dataclass(frozen=True)
class StrainReading:
    """Raw counts of F1, F2, F3 (0..4095)."""

    raw: tuple[int, int, int]

    def __post_init__(self) -> None:
        if len(self.raw) != 3:
            raise ValueError(f"hand.strain: expected 3 values, got {len(self.raw)}")
        vals = tuple(int(v) for v in self.raw)
        for v in vals:
            if not RAW_MIN <= v <= RAW_MAX:
                raise ValueError(f"hand.strain: {v} outside {RAW_MIN}..{RAW_MAX}")
        object.__setattr__(self, "raw", vals)

    @classmethod
    def trusted(cls, raw: tuple[int, int, int]) -> StrainReading:
        """A reading of 3 ints already checked to be in range (`hal._values.trusted`)."""
        return trusted(cls, raw=raw)


class StrainGauges(abc.ABC):
    """The three fingertip strain gauges."""

    @abc.abstractmethod
    def read(self) -> StrainReading:
        """The newest raw reading."""
