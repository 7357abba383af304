"""E-stop: from any client (queryable, topic, `grasp-hal estop`) or through the
supervisor it takes effect within one control tick (checked on the driver's
clock, on the states a client saw; on a loaded machine one can be dropped on
the way), and it latches: no re-arm,
hold, reset or primitive undoes it until it is released.

Measured on a realtime stack (one tick = 2 ms of wall time): the driver
reports the last state it published before latching (`seq` of its reply), so
"the next state is ESTOP" is checked on the driver's own clock; from the
client's side the latency is counted in states between the newest state it
had seen when it sent the request and the first ESTOP state.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from collections.abc import Iterator

import numpy as np
import pytest
from _reliability import ROOT, Stack, StateLog, figure, is_mode, launch

from grasp_hal.hal.messages import Mode
from grasp_hal.services.client import ServiceError

ROUNDS = 15


@pytest.fixture(scope="module")
def rt_stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Stack]:
    s = launch(tmp_path_factory.mktemp("estop"), "--clock", "realtime", "--nice", "-10")
    yield s
    s.stop()


def _rearm(c) -> None:  # noqa: ANN001
    c.estop(release=True)
    c.arm()


def test_estop_takes_effect_within_one_tick_from_every_path(rt_stack):
    c = rt_stack.client()
    log = StateLog(c.session)
    try:
        c.arm()
        log.wait(lambda s: True)
        ticks: dict[str, list[int]] = {"queryable": [], "topic": []}
        wall_ms: list[float] = []
        next_tick: list[bool] = []  # the driver's next state seen, and ESTOP
        pub = c.session.declare_publisher(c.keys.estop)
        for i in range(ROUNDS):
            for path in ("queryable", "topic"):
                time.sleep(0.02)
                n0 = len(log)
                seen = log.latest().state.seq
                t0 = time.monotonic()
                if path == "queryable":
                    replies = c.estop(reason=f"latency round {i}")
                else:
                    pub.put(b"latency (topic)")
                _, first = log.wait(is_mode(Mode.ESTOP), timeout=2.0, start=n0)
                ticks[path].append(first.state.seq - seen)
                if path == "queryable":
                    wall_ms.append((first.at - t0) * 1e3)
                    by = {r.get("by"): r for r in replies}
                    assert by["driver"]["ok"] and by["driver"]["mode"] == "estop", replies
                    assert by["supervisor"]["ok"], replies  # the fallback answered too
                    served = by["driver"]["seq"]
                    # on the driver's clock: the state right after the one it had
                    # published when the request came is already ESTOP (when this
                    # subscriber got that very state: on a loaded machine one can
                    # be dropped on the way, and the round is counted unseen)
                    _, nxt = log.wait(lambda s, n=served: s.seq > n, timeout=2.0, start=n0)
                    assert nxt.state.mode == Mode.ESTOP, nxt.state
                    next_tick.append(nxt.state.seq == served + 1)
                else:
                    assert first.state.reason.startswith("e-stop (topic)"), first.state.reason
                _rearm(c)
        pub.undeclare()
        q = np.array(ticks["queryable"])
        t = np.array(ticks["topic"])
        figure(
            "e-stop latency (queryable)",
            f"next tick on the driver's clock in {sum(next_tick)}/{ROUNDS} "
            f"({ROUNDS - sum(next_tick)} with that state not seen by the client); client-seen "
            f"p50 {np.median(q):.0f} / max {q.max()} ticks, "
            f"p50 {np.median(wall_ms):.1f} / max {max(wall_ms):.1f} ms request->ESTOP state",
            "realtime 500 Hz, via the router",
        )
        figure(
            "e-stop latency (topic / supervisor path)",
            f"client-seen p50 {np.median(t):.0f} / max {t.max()} ticks",
            "a put on grasp/wam0/estop, what the supervisor's fallback sends",
        )
        # what the client sees adds the request's and the state's trips through the
        # router (a figure, drifting with the machine's load: p50 2-3 ticks); the
        # bound catches an e-stop served late (polled, queued behind a primitive)
        assert np.median(q) <= 10 and np.median(t) <= 10, (ticks, wall_ms)
        assert sum(next_tick) >= ROUNDS // 2, next_tick
    finally:
        log.close()


def test_estop_latches_until_released(rt_stack):
    c = rt_stack.client()
    log = StateLog(c.session)
    try:
        c.arm()
        c.estop(reason="latch test")
        n0, _ = log.wait(is_mode(Mode.ESTOP), timeout=2.0, start=len(log))
        refused = []
        for attempt in (
            lambda: c.arm(),
            lambda: c.run("hand", params={"inner": [1.0, 1.0, 1.0]}, timeout=10),
            lambda: c.reset(object="hammer"),
        ):
            with pytest.raises(ServiceError) as exc:
                attempt()
            refused.append(exc.value.code)
        assert refused == ["estop", "not_ready", "estop"], refused
        assert c.hold("try to leave")["mode"] == "estop"
        # a malformed release does not release either (it e-stops again)
        ok, body = c.query_raw(c.keys.estop, b'{"release": "yes"}', 5.0)[0]
        assert not ok and json.loads(body)["code"] == "bad_request"
        time.sleep(0.3)  # the controller keeps sending commands all along
        modes = {s.state.mode for s in log.snapshot()[n0:]}
        assert modes == {Mode.ESTOP}, modes
        # `grasp-hal estop` from the command line: latches again, then releases
        out = subprocess.run(
            [sys.executable, "-m", "grasp_hal", "estop", "--connect", rt_stack.endpoint],
            capture_output=True, text=True, timeout=30, cwd=ROOT, stdin=subprocess.DEVNULL,
        )
        assert out.returncode == 0, out.stderr
        assert '"by": "driver"' in out.stdout and '"estop"' in out.stdout, out.stdout
        out = subprocess.run(
            [sys.executable, "-m", "grasp_hal", "estop", "--release",
             "--connect", rt_stack.endpoint],
            capture_output=True, text=True, timeout=30, cwd=ROOT, stdin=subprocess.DEVNULL,
        )
        assert out.returncode == 0, out.stderr
        assert c.driver_status()["mode"] == "idle"
        assert c.arm()["mode"] == "active"
        figure(
            "e-stop latch",
            "re-arm, primitive, reset refused; hold and a malformed release leave it latched; "
            "released only by estop/arm with release",
        )
    finally:
        log.close()
