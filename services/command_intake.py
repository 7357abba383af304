"""The driver's command intake: each command decoded as it arrives, checked against the states
published, and handed to the loop in seq order (duplicates, floods and two writers counted)."""

from __future__ import annotations

import logging
import time
from typing import Any

import msgpack
import zenoh

from grasp_hal.hal.errors import MessageError
from grasp_hal.hal.messages import MAX_MESSAGE_BYTES, CommandMsg, command_from_map, decode_command

log = logging.getLogger("grasp.driver")

#: Commands kept for the loop to decode between two ticks (normally one).
MAX_PENDING = 32
#: Commands remembered by seq (duplicates, and what lockstep waits for).
RECENT = 64


class CommandIntake:
    """The command callbacks of `DriverNode` (mixed in: they use the node's counters and lock)."""

    def _on_command(self, sample: zenoh.Sample) -> None:
        self._on_command_bytes(sample.payload.to_bytes())

    def _on_command_bytes(self, raw: bytes) -> None:
        """Queue every command, decoded here: it normally arrives while the loop
        waits, so the decode is off the tick's critical path (a late one contends
        for the GIL with a tick, briefly). A flood is dropped undecoded; a bad
        command is counted by the loop, in arrival order."""
        t = time.monotonic()
        body, seq = _peek(raw)
        item: CommandMsg | MessageError | None = None
        if body is not None and len(self._pending) < MAX_PENDING:
            try:
                item = command_from_map(body)
            except MessageError as exc:
                item = exc
        with self._lock:
            if len(self._pending) >= MAX_PENDING:  # a flood: drop without decoding
                self.dropped += 1
                self.last_drop = f"command flood: more than {MAX_PENDING} commands in one tick"
                return
            if seq is None:
                self._pending.append(raw)  # decoded by the loop for its error message
                return
            self.received += 1
            if seq > self._published:
                self.future += 1  # answers a state never published: a rogue or confused sender
                self.last_drop = (
                    f"command.seq {seq} answers no published state (last {self._published})"
                )
                return
            prev = self._recent.get(seq)
            if prev == raw:
                self.duplicates += 1  # the controller answering a re-sent state again: not a second writer
                return
            if prev is None:
                self._recent[seq] = raw
                if len(self._recent) > RECENT:
                    self._recent.popitem(last=False)
            if seq > self._newest_seq:
                self._newest_seq = seq
                i = seq % self._ring
                if self._pub_seq[i] == seq:
                    self.latency.add(t - self._pub_t[i])
            self._pending.append(raw if item is None else item)
        self.wake.set()

    def _take_commands(self) -> list[CommandMsg]:
        """The valid commands received since the last tick, by seq; a bad one is dropped
        and counted, never applied. One older than the command applied last is
        superseded; a second one for the same state (two writers) replaces the first
        while it waits to be due."""
        with self._lock:
            pending, self._pending = self._pending, []
        taken: dict[int, CommandMsg] = {}
        for item in pending:
            if isinstance(item, bytes):
                try:
                    item = decode_command(item)
                except MessageError as exc:
                    item = exc
            if isinstance(item, MessageError):
                self._count_drop(item)
                continue
            cmd = item
            if cmd.seq < self.core.cmd_seq:
                self.superseded += 1  # older than the one applied: it can never act
                continue
            if cmd.seq in taken or cmd.seq == self.core.cmd_seq or self.core.holds(cmd.seq):
                self.conflicts += 1  # two valid commands for one state: two writers
                if cmd.seq == self.core.cmd_seq:
                    continue  # the first one already acted
            taken[cmd.seq] = cmd
        return [taken[k] for k in sorted(taken)]

    def _count_drop(self, exc: Exception) -> None:
        self.dropped += 1
        self.last_drop = str(exc)
        if self.dropped <= 5 or self.dropped % 1000 == 0:
            log.warning("command dropped (%d so far): %s", self.dropped, exc)


def _peek(raw: bytes) -> tuple[dict[str, Any] | None, int | None]:
    """A command's map as `hal.messages.unpack` gives it, and its ``seq``, without
    checking the rest; (None, None) when there is no such map or no valid seq."""
    if len(raw) > MAX_MESSAGE_BYTES:
        return None, None
    try:
        d = msgpack.unpackb(raw, raw=False, strict_map_key=True)
    except Exception:
        return None, None
    seq = d.get("seq") if isinstance(d, dict) else None
    if isinstance(seq, bool) or not isinstance(seq, int) or seq < 0:
        return None, None
    return d, seq
