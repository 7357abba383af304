"""Helpers of the reliability tests: stacks with fault injection, a state log,
the palm from joint states, figures for RELIABILITY.md.

The stacks are the real programs (`grasp-hal launch`, or the driver and the
controller started by hand) on loopback or in network namespaces made here;
see tests/services/_service_stack.py for the launcher they reuse.
"""

from __future__ import annotations

import json
import os
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import zenoh

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "services"))

import _service_stack  # noqa: E402
from _service_stack import ROOT, Stack, launch, pid_gone, wait_gone  # noqa: E402

from grasp_hal.hal.messages import Mode, StateMsg, decode_state  # noqa: E402
from grasp_hal.services.client import ServiceError  # noqa: E402

__all__ = [
    "ROOT",
    "FIGURES",
    "Goal",
    "Stack",
    "StateLog",
    "figure",
    "launch",
    "launch_on",
    "launch_with_env",
    "listen_ports",
    "palm_of",
    "pid_gone",
    "run_rearmed",
    "wait_gone",
]

#: Figures measured by the tests of this run: name -> (value, how it was measured).
FIGURES: dict[str, tuple[str, str]] = {}


def figure(name: str, value: str, how: str = "") -> None:
    """Print a measured figure (pytest -s shows it) and keep it for the summary."""
    FIGURES[name] = (value, how)
    print(f"\n[reliability] {name}: {value}" + (f"  ({how})" if how else ""), flush=True)


def launch_with_env(tmp_path: Path, env: dict[str, str], *args: str) -> Stack:
    """`launch` with extra environment variables (the supervisor passes its
    environment on to the driver and the controller)."""
    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        return launch(tmp_path, *args)
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def launch_on(tmp_path: Path, port: int, *args: str) -> Stack:
    """`launch` on a given loopback port (a restart on the same endpoint)."""
    free_port = _service_stack.free_port
    _service_stack.free_port = lambda: port
    try:
        deadline = time.monotonic() + 10
        while True:
            try:
                return launch(tmp_path, *args)
            except RuntimeError:  # the old listener may linger a moment
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)
    finally:
        _service_stack.free_port = free_port


# ------------------------------------------------------------------ states


class Seen:
    """One state message and its arrival time; decoded when first looked at."""

    __slots__ = ("at", "_raw", "_state")

    def __init__(self, at: float, raw: bytes) -> None:
        self.at = at  # time.monotonic() of arrival in this process
        self._raw = raw
        self._state: StateMsg | None = None

    @property
    def state(self) -> StateMsg:
        if self._state is None:
            self._state = decode_state(self._raw)
        return self._state


class StateLog:
    """Every state message of a session, with its arrival time (the callback
    only stores the bytes: a test process must not load the machine)."""

    def __init__(self, session: zenoh.Session, key: str = "grasp/wam0/state") -> None:
        self._lock = threading.Lock()
        self._cv = threading.Condition(self._lock)
        self.items: list[Seen] = []
        self._sub = session.declare_subscriber(key, self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        item = Seen(time.monotonic(), sample.payload.to_bytes())
        with self._cv:
            self.items.append(item)
            self._cv.notify_all()

    def close(self) -> None:
        try:
            self._sub.undeclare()
        except zenoh.ZError:
            pass

    def snapshot(self) -> list[Seen]:
        with self._lock:
            return list(self.items)

    def latest(self) -> Seen | None:
        with self._lock:
            return self.items[-1] if self.items else None

    def wait(
        self, pred: Callable[[StateMsg], bool], timeout: float = 5.0, start: int = 0
    ) -> tuple[int, Seen]:
        """(index, item) of the first state from index `start` on matching `pred`."""
        deadline = time.monotonic() + timeout
        i = start
        while True:
            with self._cv:
                items = self.items[i:]
            for item in items:
                if pred(item.state):
                    return i, item
                i += 1
            left = deadline - time.monotonic()
            if left <= 0:
                last = self.latest()
                raise TimeoutError(
                    f"no matching state within {timeout:g} s; last: "
                    + ("none" if last is None else f"{last.state.mode.value} {last.state.reason!r}")
                )
            with self._cv:
                if len(self.items) <= i:
                    self._cv.wait(min(left, 0.05))

    def __len__(self) -> int:
        with self._lock:
            return len(self.items)


def is_mode(mode: Mode) -> Callable[[StateMsg], bool]:
    return lambda s: s.mode == mode


_MODEL = None


def palm_of(state: StateMsg) -> np.ndarray:
    """Palm centre [m, base frame] from the measured joint angles (the controller's model)."""
    global _MODEL
    if _MODEL is None:
        from grasp_hal.robot_model.dynamics import RobotModel

        _MODEL = RobotModel()
    _MODEL.update(state.robot.arm.q, np.zeros(7), state.robot.hand)
    return _MODEL.palm_pose().pos.copy()


# ------------------------------------------------------------------ goals


class Goal(threading.Thread):
    """A primitive run by its own client in the background, as `grasp-hal run` would."""

    def __init__(self, stack, name: str, params: dict) -> None:  # noqa: ANN001
        super().__init__(daemon=True)
        self.stack, self.name, self.params = stack, name, params
        self.reply: dict | None = None
        self.error: ServiceError | None = None
        self.ended_at: float | None = None
        self.start()

    def run(self) -> None:
        with self.stack.client() as c:
            try:
                self.reply = c.run(self.name, params=self.params, timeout=60)
            except ServiceError as exc:
                self.error = exc
            self.ended_at = time.monotonic()


def run_rearmed(c, name: str, params: dict, attempts: int = 6, timeout: float = 60) -> dict:  # noqa: ANN001
    """Arm, then run a primitive; on a realtime stack of a loaded machine the
    driver may hold the arm before or during it (the watchdog after a late
    tick, or the controller's driver-lost check after 100 ms without a state: safe,
    but not what is being tested): re-arm and try again. `RETRIES`
    counts them (and names a joint-velocity hold if one still happens)."""
    reply: dict = {}
    for _ in range(attempts):
        try:
            c.arm()
            reply = c.run(name, params=params, timeout=timeout)
        except ServiceError as exc:
            # a hold, or states late by 100 ms (the controller's driver-lost check)
            if not ((exc.code == "not_ready" and "HOLD" in exc.message) or exc.code == "driver_lost"):
                raise
            reply = {"success": False, "stage": "not_ready", "reason": exc.message}
        else:
            if reply.get("success") or "driver entered HOLD" not in str(reply.get("reason")):
                return reply
        RETRIES.append(str(reply.get("reason") or reply.get("message")))
        time.sleep(0.1)
    return reply


#: Why `run_rearmed` had to try again (reported in the figures).
RETRIES: list[str] = []


# ------------------------------------------------------------------ processes


def listen_ports(pid: int) -> list[int]:
    """TCP ports process `pid` listens on (from /proc: its socket inodes)."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            link = os.readlink(fd)
        except OSError:
            continue
        if link.startswith("socket:["):
            inodes.add(link[8:-1])
    ports = []
    for table in ("tcp", "tcp6"):
        try:
            lines = Path(f"/proc/{pid}/net/{table}").read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            f = line.split()
            if f[3] == "0A" and f[9] in inodes:  # LISTEN
                ports.append(int(f[1].rsplit(":", 1)[1], 16))
    return sorted(set(ports))


@contextmanager
def peer_session(*endpoints: str) -> Iterator[zenoh.Session]:
    """A Zenoh peer connected straight to the given peers (no router)."""
    cfg = zenoh.Config()
    cfg.insert_json5("mode", json.dumps("peer"))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("listen/endpoints", "[]")
    cfg.insert_json5("connect/endpoints", json.dumps(list(endpoints)))
    with zenoh.open(cfg) as s:
        yield s
