"""Requests and replies on the pucks' bus, on top of a `CanBus`.

`PuckBus` sends GETs, SETs and packed torques, and `collect()`s the replies a
cycle expects, keyed by what they are (`ReplyKey`), until all have come or the
timeout passes. Configure-time helpers (`get`, `get_many`, `wake`) are built on
the same two steps.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

from grasp_hal.drivers.barrett import protocol as pr
from grasp_hal.drivers.barrett.can_bus import CanBus, CanFrame
from grasp_hal.hal.errors import ConfigurationError, MessageError


class ReplyKey(NamedTuple):
    """What a reply is: `kind` ("P", "prop", "F", "T", "A"), its node, its property."""

    kind: str
    node: int
    prop: int = -1


def position_key(node: int) -> ReplyKey:
    return ReplyKey("P", node)


def prop_key(node: int, prop: int) -> ReplyKey:
    return ReplyKey("prop", node, int(prop))


@dataclass
class Replies:
    """The replies one `collect()` gathered, and what it saw besides."""

    values: dict[ReplyKey, Any] = field(default_factory=dict)
    missing: set[ReplyKey] = field(default_factory=set)
    bad_frames: int = 0
    stray_frames: int = 0


_FT_KINDS = {pr.Group.FT_FORCE: "F", pr.Group.FT_TORQUE: "T", pr.Group.FT_ACCEL: "A"}


def decode_reply(frame: CanFrame) -> tuple[ReplyKey, Any] | None:
    """Key and value of a frame a puck sent to the host, or None if it is not one.

    Raises:
        MessageError: the frame is a reply but its payload does not decode.
    """
    from_id, to_id = pr.decode_bus_id(frame.can_id)
    if from_id == pr.HOST_ID:
        return None  # another host's request, or our own echoed back
    if to_id == pr.Group.MOTOR_POSITION:
        return position_key(from_id), pr.decode_position(frame.data)
    if to_id == pr.Group.OTHER:
        prop, value = pr.decode_property_reply(frame.data)
        return prop_key(from_id, prop), value
    kind = _FT_KINDS.get(to_id)  # type: ignore[call-overload]
    if kind is not None:
        return ReplyKey(kind, from_id), pr.decode_triplet(frame.data)
    return None


class PuckBus:
    """The pucks' protocol over one `CanBus`; single-threaded, owned by the driver."""

    def __init__(self, bus: CanBus, clock: Callable[[], float] = time.monotonic) -> None:
        self.bus = bus
        self._clock = clock  # real time: bounds how long we wait for replies
        self.bad_frames = 0
        self.stray_frames = 0

    @property
    def name(self) -> str:
        return self.bus.name

    # ------------------------------------------------------------ sending

    def send_get(self, to_id: int, prop: int) -> None:
        """Ask node or group `to_id` for property `prop`."""
        self.bus.send(CanFrame(pr.node_bus_id(to_id), pr.encode_get(prop)))

    def send_set(self, to_id: int, prop: int, value: int) -> None:
        """Set property `prop` of node or group `to_id` to `value` (32-bit)."""
        self.bus.send(CanFrame(pr.node_bus_id(to_id), pr.encode_set(prop, value)))

    def send_packed_torques(self, group: int, prop: int, torques: Sequence[int]) -> None:
        """One packed-torque frame to a torque group (1-4 pucks)."""
        self.bus.send(CanFrame(pr.node_bus_id(group), pr.pack_torques(prop, torques)))

    # ---------------------------------------------------------- receiving

    def collect(self, expected: Iterable[ReplyKey], timeout: float) -> Replies:
        """Receive until every expected reply has come or `timeout` [s] has passed.

        Frames that are not expected are counted as stray (e.g. a late reply of
        the previous cycle) and dropped; frames that do not decode are counted
        as bad and dropped. Past the deadline, frames already received are still
        read: a reply that came in time is not lost because this thread was slow.
        """
        want = set(expected)
        out = Replies()
        deadline = self._clock() + timeout
        while want:
            frame = self.bus.recv(max(0.0, deadline - self._clock()))
            if frame is None:
                break
            try:
                decoded = decode_reply(frame)
            except MessageError:
                out.bad_frames += 1
                continue
            if decoded is None or decoded[0] not in want:
                out.stray_frames += 1
                continue
            key, value = decoded
            out.values[key] = value
            want.discard(key)
        out.missing = want
        self.bad_frames += out.bad_frames
        self.stray_frames += out.stray_frames
        return out

    def discard_late(self) -> int:
        """Drop the frames already received (late replies of an earlier cycle), counted as stray.

        Called before a cycle's requests: a late reply left queued would be taken
        for this cycle's, and this cycle's for the next one's, so one late burst
        would put every later reading a cycle behind and starve the slow polls.
        """
        n = 0
        while self.bus.recv(0.0) is not None:
            n += 1
        self.stray_frames += n
        return n

    # ------------------------------------------------ configure-time helpers

    def get_many(self, nodes: Sequence[int], prop: int, timeout: float) -> dict[int, int]:
        """Property `prop` of each node in `nodes` (one GET each); missing ones left out."""
        for n in nodes:
            self.send_get(n, prop)
        got = self.collect([prop_key(n, prop) for n in nodes], timeout)
        return {k.node: int(v) for k, v in got.values.items()}

    def get(self, node: int, prop: int, timeout: float) -> int | None:
        """Property `prop` of one node, or None if it did not answer within `timeout` [s]."""
        return self.get_many([node], prop, timeout).get(node)

    def require(
        self, nodes: Sequence[int], prop: int, timeout: float, what: Callable[[int], str]
    ) -> dict[int, int]:
        """Like `get_many`, but every node must answer.

        Raises:
            ConfigurationError: naming the silent nodes (``what(node)`` describes one).
        """
        got = self.get_many(nodes, prop, timeout)
        silent = [n for n in nodes if n not in got]
        if silent:
            names = ", ".join(what(n) for n in silent)
            raise ConfigurationError(
                f"barrett driver: {names} did not answer on {self.name} within "
                f"{timeout * 1000:g} ms; check that the WAM is powered, the hand and F/T "
                f"are plugged in, and the CAN cable is connected and terminated"
            )
        return got

    def wake(
        self,
        nodes: Sequence[int],
        timeout: float,
        wake_up_time: float,
        what: Callable[[int], str],
        sleep: Callable[[float], None] = time.sleep,
    ) -> list[int]:
        """Wake the pucks still in their monitor (``Puck::wake``); returns those woken.

        Pucks are woken one at a time with a pause between, because talking
        while a transceiver comes online can put the host bus-off (libbarrett).

        Raises:
            ConfigurationError: a puck is silent, or is still not READY after waking.
        """
        stat = self.require(nodes, pr.MotorProp.STAT, timeout, what)
        asleep = [n for n in nodes if stat[n] == pr.PuckStatus.RESET]
        if not asleep:
            return []
        for n in asleep:
            self.send_set(n, pr.MotorProp.STAT, pr.PuckStatus.READY)
            sleep(0.002)
        sleep(wake_up_time)
        stat = self.get_many(asleep, pr.MotorProp.STAT, timeout)
        failed = [n for n in asleep if stat.get(n) != pr.PuckStatus.READY]
        if failed:
            detail = ", ".join(
                f"{what(n)} (STAT={stat[n]})" if n in stat else f"{what(n)} (no reply)"
                for n in failed
            )
            raise ConfigurationError(
                f"barrett driver: failed to wake {detail} on {self.name} after "
                f"{wake_up_time:g} s; power-cycle the WAM (Shift+Idle after E-stop) and retry"
            )
        return asleep
