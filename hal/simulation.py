"""Capabilities a driver may have beyond its four devices, as protocols.

A driver has a capability when it implements the protocol's methods
(``isinstance(driver, SimulatedTrials)``): the sim driver has them, the Barrett
driver on the emulated WAM has the trials (delegated to the emulator's world),
and a driver of a real robot has none. The driver process serves a request
only when its driver has the capability it needs, and refuses it otherwise.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable


@runtime_checkable
class SimulatedTrials(Protocol):
    """A simulated world with trials: reset one, look at it, and know its truth.

    Its driver's latency is modelled, not real, and a lockstep clock may hold
    its time still: nothing in it moves unless the driver cycles.
    """

    def reset_trial(
        self,
        object: str | dict[str, Any] | None = None,  # noqa: A002 - the request's field
        seed: int = 0,
        perception_error: dict[str, Any] | None = None,
        position: tuple[float, float] | None = None,
        yaw: float | None = None,
    ) -> dict[str, Any]:
        """Robot to its ready posture, the object placed at a seeded pose.

        Returns the trial: ``object``, ``spec``, ``seed``, ``true`` and ``perceived``
        poses, ``surface``, ``frame``. A refused trial (ValueError, TypeError or a
        HalError naming the field) changes nothing.
        """
        ...

    def perceive(self) -> dict[str, Any]:
        """Look again: the object where it is now, seen with a fresh perception error.

        Raises ConfigurationError before any trial.
        """
        ...

    def object_pose(self) -> tuple[Any, Any]:
        """The object's true position and quaternion (wxyz), robot base frame: for scoring only."""
        ...

    def trial_truth(self) -> dict[str, Any]:
        """The trial's record for scoring: the highest clearance over the table, the lift-off
        offset from the palm, the clearance, speed and spin now, the looks taken."""
        ...


@runtime_checkable
class SensorFaults(Protocol):
    """Sensor and finger faults injected on request (reliability tests)."""

    def inject_fault(self, name: str, value: Any = True) -> None:
        """Set fault `name` (`value` None clears it); ValueError for an unknown one."""
        ...


@runtime_checkable
class VideoRecording(Protocol):
    """An offscreen rendering of the simulated scene into a video file."""

    def start_video(self, path: str, fps: int = 30) -> None: ...

    def stop_video(self) -> int:
        """Finish the video; the number of frames written."""
        ...


@runtime_checkable
class Diagnostics(Protocol):
    """Counters a driver keeps about its devices (bad frames, silent nodes, ...)."""

    def diagnostics(self) -> dict[str, Any]:
        """A JSON-able map of the counters."""
        ...
