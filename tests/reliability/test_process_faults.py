"""Processes killed in the real stack: the controller mid-motion, the driver
during a goal, the supervisor with the arm armed.

Each test prints what it measured (run with -s); the figures go to
RELIABILITY.md.
"""

from __future__ import annotations

import os
import signal
import time

import numpy as np
import pytest
from _reliability import (
    Goal,
    StateLog,
    figure,
    is_mode,
    launch,
    launch_on,
    listen_ports,
    palm_of,
    peer_session,
    run_rearmed,
    wait_gone,
)

from grasp_hal.hal.messages import Mode

#: Palm speed of the killed move [m/s]: the compliant landing and grasping run
#: at 0.04 m/s at most; 0.05 is a slow transit.
MOVE_SPEED = 0.05
WATCHDOG_TICKS = 5
DRIFT_LIMIT_M = 0.005


def _palm_speed(log: StateLog, n: int = 20) -> float:
    a = log.snapshot()[-n:]
    dt = a[-1].state.t - a[0].state.t
    return float(np.linalg.norm(palm_of(a[-1].state) - palm_of(a[0].state)) / dt) if dt else 0.0


def _kill_controller_mid_move(stack, clock: str, speed: float = MOVE_SPEED, attempts: int = 4) -> None:  # noqa: ANN001, E501
    c = stack.client()
    log = StateLog(c.session)
    try:
        lost = []
        for attempt in range(attempts):
            c.arm()
            s0 = log.wait(is_mode(Mode.ACTIVE), timeout=5, start=len(log))[1].state
            side = 1.0 if attempt % 2 == 0 else -1.0
            target = (palm_of(s0) + np.array([0.0, side * 0.12, 0.0])).tolist()
            goal = Goal(stack, "move", {"pos": target, "speed": speed})
            deadline = time.monotonic() + 10
            while goal.ended_at is None and time.monotonic() < deadline:
                if len(log) > 30 and log.latest().state.mode == Mode.ACTIVE and (
                    _palm_speed(log) > 0.9 * speed
                ):
                    break
                time.sleep(0.01)
            if goal.ended_at is not None or log.latest().state.mode != Mode.ACTIVE:
                # realtime on a loaded machine: the watchdog or a joint limit held
                # the arm before the kill; that was safe, but not this test
                goal.join(10)
                lost.append((goal.reply or {}).get("reason") or str(goal.error))
                time.sleep(0.3)
                continue
            v = _palm_speed(log)
            pid = c.health()["processes"]["controller"]["pid"]
            n0 = len(log)
            before = log.latest().state
            killed = time.monotonic()
            os.kill(pid, signal.SIGKILL)
            i, held = log.wait(is_mode(Mode.HOLD), timeout=5, start=n0)
            goal.join(5)
            assert goal.ended_at is not None, "the client's query hangs"
            query_ms = (goal.ended_at - killed) * 1e3
            time.sleep(1.0)
            after = log.snapshot()[i:]
            p_hold = palm_of(after[0].state)
            drift = max(np.linalg.norm(palm_of(s.state) - p_hold) for s in after[::5])
            from_kill = max(np.linalg.norm(palm_of(s.state) - palm_of(before)) for s in after[::5])
            modes = {s.state.mode for s in after}
            hold_ms = (held.at - killed) * 1e3
            ticks = held.state.seq - held.state.cmd_seq  # since the state the last command answered
            sim_ms = (held.state.t - before.t) * 1e3
            tag = f"{clock}, {speed:g} m/s move"
            figure(
                f"controller SIGKILL -> HOLD ({tag})",
                f"{hold_ms:.1f} ms wall, {ticks} ticks after the last applied command, "
                f"{sim_ms:.0f} ms of robot time; reason {held.state.reason!r}",
                f"move at {v:.3f} m/s",
            )
            figure(
                f"arm drift after HOLD ({tag})",
                f"{drift * 1e3:.2f} mm over 1 s (from the kill: {from_kill * 1e3:.2f} mm)",
                f"palm from joint states, move at {v:.3f} m/s",
            )
            figure(
                f"pending query ends after controller death ({tag})",
                f"{query_ms:.0f} ms, "
                + (f"error {goal.error.code}" if goal.error else f"reply {goal.reply}"),
            )
            assert modes == {Mode.HOLD}, modes  # stays held until an explicit re-arm
            assert held.state.reason.startswith(("watchdog", "hold requested: controller")), (
                held.state.reason
            )
            if clock == "realtime":
                assert ticks <= WATCHDOG_TICKS + 3, held.state  # the 10 ms time-out, +1 or 2 late
            else:
                # lockstep: the driver does not step on without commands, but for the
                # periods the modelled latency had already queued
                assert ticks <= WATCHDOG_TICKS + 3, held.state
            # at transit speed (0.1 m/s) the sim's hold brakes in about 4-5 mm: the
            # 5 mm bound is met at the slow speeds of landing and grasping
            assert drift < (DRIFT_LIMIT_M if speed <= MOVE_SPEED else 2 * DRIFT_LIMIT_M), drift
            assert goal.error is not None, goal.reply  # an error, never a success
            assert goal.error.code in ("unreachable", "shutdown"), goal.error.body
            assert query_ms < 1000, query_ms
            break
        else:
            pytest.fail(f"the arm never reached the kill in motion: {lost}")
        # the supervisor restarts the controller; the driver stays held until re-armed
        deadline = time.monotonic() + 30
        while True:
            new = c.health()["processes"]["controller"]
            if new["pid"] != pid and new["alive"] and new["running"]:
                break
            assert time.monotonic() < deadline, new
            time.sleep(0.1)
        while c.controller_status()["states"] == 0:
            assert time.monotonic() < deadline
            time.sleep(0.05)
        assert log.latest().state.mode == Mode.HOLD
        stack.ready["pids"]["controller"] = new["pid"]  # so teardown checks the new one
        reply = run_rearmed(c, "hand", {"inner": [1.0, 1.0, 1.0]})
        assert reply["success"] is True, reply
    finally:
        log.close()


@pytest.mark.parametrize("speed", [MOVE_SPEED, 0.10])
def test_controller_killed_mid_motion_lockstep(tmp_path, speed):
    stack = launch(tmp_path, "--clock", "lockstep")
    try:
        _kill_controller_mid_move(stack, "lockstep", speed)
    finally:
        stack.stop()


def test_controller_killed_mid_motion_realtime(tmp_path):
    stack = launch(tmp_path, "--clock", "realtime", "--nice", "-10")
    try:
        _kill_controller_mid_move(stack, "realtime")
    finally:
        stack.stop()


def test_driver_killed_error_reply_within_200_ms_and_restart(tmp_path):
    """Extends tests/services' lost-driver test with the figure and the restart."""
    stack = launch(tmp_path, "--clock", "lockstep")
    try:
        c = stack.client()
        goal = Goal(stack, "hand", {"inner": [2.0] * 3, "speed": 0.05})
        deadline = time.monotonic() + 10
        while not c.controller_status()["busy"]:
            assert time.monotonic() < deadline
            time.sleep(0.02)
        time.sleep(0.2)
        old = stack.ready["pids"]["driver"]
        killed = time.monotonic()
        os.kill(old, signal.SIGKILL)
        goal.join(10)
        ms = (goal.ended_at - killed) * 1e3
        figure("driver SIGKILL -> error reply", f"{ms:.0f} ms, code {goal.error and goal.error.code}")
        assert goal.error is not None and goal.error.code == "driver_lost", goal.reply
        assert ms < 200, ms
        # does the supervisor restart the driver, and does it come up IDLE?
        deadline = time.monotonic() + 8
        while time.monotonic() < deadline:
            d = c.health()["processes"]["driver"]
            if d["restarts"] and d["alive"] and d["pid"] != old:
                break
            time.sleep(0.1)
        else:
            figure("driver restarted by the supervisor", f"no ({d})")
            pytest.fail(f"the supervisor did not restart the lost driver: {d}")
        stack.ready["pids"]["driver"] = d["pid"]
        first = c.wait_state(lambda s: True, timeout=10)
        assert first.mode == Mode.IDLE, first
        assert c.driver_status()["mode"] == "idle"
        figure("driver restarted by the supervisor", f"yes, comes up {first.mode.value}")
    finally:
        stack.stop()


def test_supervisor_killed_children_hold_then_a_new_launch_works(tmp_path):
    stack = launch(tmp_path, "--clock", "lockstep")
    port = int(stack.endpoint.rsplit(":", 1)[1])
    children = [stack.ready["pids"]["driver"], stack.ready["pids"]["controller"]]
    c = stack.client()
    c.arm()
    c.close()
    stack.clients.clear()
    ports = listen_ports(children[0])
    assert ports, "the driver listens on no port"
    # watch the driver directly, peer to peer: the router is about to go
    with peer_session(*[f"tcp/127.0.0.1:{p}" for p in ports]) as peer:
        log = StateLog(peer)
        try:
            log.wait(is_mode(Mode.ACTIVE), timeout=5)
            n0 = len(log)
            killed = time.monotonic()
            os.kill(stack.proc.pid, signal.SIGKILL)
            stack.proc.wait(5)
            i, held = log.wait(is_mode(Mode.HOLD), timeout=5, start=n0)
            hold_ms = (held.at - killed) * 1e3
            assert "supervisor lost" in held.state.reason, held.state.reason
            gone = wait_gone(children, 10.0)
            exit_s = time.monotonic() - killed
            later = log.snapshot()[i:]
            assert {s.state.mode for s in later} == {Mode.HOLD}  # held until it exited
            p0 = palm_of(later[0].state)
            drift = max(np.linalg.norm(palm_of(s.state) - p0) for s in later[::5])
        finally:
            log.close()
    assert gone == [], gone
    figure(
        "supervisor SIGKILL -> driver HOLD",
        f"{hold_ms:.1f} ms ({held.state.reason!r}); children exited after {exit_s:.1f} s; "
        f"drift in HOLD {drift * 1e3:.2f} mm",
    )
    assert drift < DRIFT_LIMIT_M
    # a restarted `grasp-hal launch` on the same endpoint starts fresh children
    stack2 = launch_on(tmp_path, port, "--clock", "lockstep")
    try:
        assert stack2.endpoint == stack.endpoint
        c2 = stack2.client()
        first = c2.wait_state(lambda s: True, timeout=5)
        assert first.mode == Mode.IDLE, first  # a fresh driver is never ACTIVE
        assert set(stack2.ready["pids"].values()).isdisjoint(children)
        reply = c2.run("hand", params={"inner": [1.0, 1.0, 1.0]}, timeout=60)
        assert reply["success"] is True, reply
        figure("supervisor restarted", "new launch on the same endpoint: fresh children, IDLE, works")
    finally:
        stack2.stop()
        stack.stop()
