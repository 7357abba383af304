"""A primitive's "look again" on the lockstep clock is awaited in the tick, before
its command goes out, so the driver (waiting for that command) answers at the state
the look was asked at; in real time it is awaited in a thread (the robot does not
wait). In 700 lockstep trials one look was taken 31 ticks late when the command
overtook the query."""

import threading
import time
from types import SimpleNamespace

import msgpack
import pytest

from grasp_hal.services.controller_config import ControllerNodeConfig
from grasp_hal.services.controller_node import ControllerNode


class _SlowSession:
    """A `get` whose single reply comes `delay` seconds after the call, as a query
    through a busy router does."""

    def __init__(self, delay: float) -> None:
        self.delay = delay
        self.asked: list[dict] = []

    def get(self, key, payload, **_kw):
        self.asked.append(msgpack.unpackb(payload))
        scene = {"ok": True, "perceived": {"pos": [0.5, 0.0, -0.33], "quat": [1, 0, 0, 0]}, "seq": 7, "late_ticks": 0}
        reply = SimpleNamespace(ok=SimpleNamespace(payload=SimpleNamespace(to_bytes=lambda: msgpack.packb(scene))),
                                err=None)

        def replies():
            time.sleep(self.delay)
            yield reply

        return replies()


class _Engine:
    def __init__(self) -> None:
        self.delivered: list[tuple] = []
        self.perceiver = None

    def deliver_perception(self, goal_id, msg, look):
        self.delivered.append((goal_id, look, threading.current_thread().name))
        return True


def _node(clock: str, delay: float):
    engine = _Engine()
    node = ControllerNode(ControllerNodeConfig(clock=clock), engine, threading.Event())
    node.session = _SlowSession(delay)
    return node, engine


def test_in_lockstep_the_look_is_in_before_the_tick_goes_on():
    node, engine = _node("lockstep", 0.05)
    node._look_again("g1", 1, 7)
    # delivered in the caller's thread (the tick), before the command could go out
    assert engine.delivered == [("g1", 1, threading.current_thread().name)]
    assert node.session.asked == [{"at_seq": 7}]


def test_in_real_time_the_tick_does_not_wait_for_the_look():
    node, engine = _node("realtime", 0.2)
    t0 = time.monotonic()
    node._look_again("g1", 1, 7)
    assert time.monotonic() - t0 < 0.15 and engine.delivered == []
    deadline = time.monotonic() + 5
    while not engine.delivered and time.monotonic() < deadline:
        time.sleep(0.01)
    assert engine.delivered and engine.delivered[0][2] == "look"


def test_the_clock_is_checked():
    with pytest.raises(ValueError, match="clock"):
        ControllerNodeConfig(clock="fast")
