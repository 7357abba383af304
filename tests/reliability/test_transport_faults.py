"""Delayed and dropped commands, injected at the driver's transport (the
test-only `GRASP_HAL_FAULT_COMMAND_*` hook of services/driver_node.py).

A command is computed for the state it answers; one answering a state older
than the watchdog (5 ticks = 10 ms) is never applied. With a delay beyond the
time-out every command is too old: the driver holds. With drops and a delay
below it the loop runs, and reports every miss.
"""

from __future__ import annotations

import time

import pytest
from _reliability import StateLog, figure, is_mode, launch_with_env

from hal.messages import Mode

WATCHDOG_TICKS = 5


def test_commands_delayed_beyond_the_watchdog_are_never_applied(tmp_path):
    stack = launch_with_env(
        tmp_path, {"GRASP_HAL_FAULT_COMMAND_DELAY_MS": "15"}, "--clock", "realtime", "--nice", "-10"
    )
    try:
        c = stack.client()
        log = StateLog(c.session)
        holds = []
        for _ in range(5):
            before = c.driver_status()
            n0 = len(log)
            c.arm()
            _, held = log.wait(is_mode(Mode.HOLD), timeout=5, start=n0)
            holds.append(held.state.reason)
            after = c.driver_status()
            assert after["applied"] == before["applied"], (before, after)  # not one applied
            assert after["lifecycle"] != "active"  # the HAL driver never left its brake
            assert after["too_old"] > before["too_old"]
        status = c.driver_status()
        log.close()
        inj = status["fault_injection"]
        figure(
            "commands delayed 15 ms (> 10 ms watchdog)",
            f"{status['applied']} applied, {status['too_old']} refused as too old, "
            f"{inj['delayed']} delivered late; 5/5 arms -> HOLD ({holds[0]!r})",
            "realtime 500 Hz",
        )
        assert all(h.startswith("watchdog: no command for") for h in holds), holds
        assert status["applied"] == 0 and status["max_age_ticks"] == 0
    finally:
        stack.stop()


def test_dropped_and_delayed_commands_are_counted_and_never_applied_stale(tmp_path):
    env = {
        "GRASP_HAL_FAULT_COMMAND_DROP": "0.2",
        "GRASP_HAL_FAULT_COMMAND_DELAY_MS": "4",
        "GRASP_HAL_FAULT_SEED": "7",
    }
    stack = launch_with_env(tmp_path, env, "--clock", "realtime", "--nice", "-10")
    try:
        c = stack.client()
        log = StateLog(c.session)
        c.arm()
        inj0 = c.driver_status(reset_stats=True)["fault_injection"]
        n0 = len(log)
        t_end = time.monotonic() + 3.0
        rearms = 0
        while time.monotonic() < t_end:
            time.sleep(0.05)
            if log.latest().state.mode != Mode.ACTIVE:
                rearms += 1  # five drops in a row (or a late tick): the watchdog held
                c.arm()
        status = c.driver_status()
        states = log.snapshot()[n0:]
        log.close()
        inj = status["fault_injection"]
        seen, dropped = inj["seen"] - inj0["seen"], inj["dropped"] - inj0["dropped"]
        holds = sorted({s.state.reason for s in states if s.state.mode == Mode.HOLD})
        figure(
            "commands dropped 20 % + delayed 4 ms",
            f"{dropped}/{seen} dropped, {status['missed']} missed ticks of {status['ticks']} "
            f"(state.missed {states[-1].state.missed}), applied {status['applied']}, "
            f"oldest applied {status['max_age_ticks']} ticks (limit {WATCHDOG_TICKS}), "
            f"{status['too_old']} too old refused, {rearms} watchdog holds in 3 s",
            "realtime 500 Hz",
        )
        assert 0.12 < dropped / seen < 0.28, (dropped, seen)
        assert status["missed"] >= 0.5 * dropped, status  # every dropped command is a missed tick
        assert states[-1].state.missed >= status["missed"] > 0
        assert 0 < status["max_age_ticks"] <= WATCHDOG_TICKS, status
        assert status["applied"] > 0.5 * status["ticks"], status
        assert all(h.startswith("watchdog") for h in holds), holds
    finally:
        stack.stop()


@pytest.fixture(autouse=True)
def _no_leak(monkeypatch):
    for k in ("GRASP_HAL_FAULT_COMMAND_DROP", "GRASP_HAL_FAULT_COMMAND_DELAY_MS"):
        monkeypatch.delenv(k, raising=False)
