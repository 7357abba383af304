"""Delayed and dropped commands, injected at the driver's transport (the
test-only `GRASP_HAL_FAULT_COMMAND_*` hook of services/command_faults.py).

A command is computed for the state it answers; one answering a state older
than the watchdog (5 ticks = 10 ms) is never applied. With a delay beyond the
time-out every command is too old: the driver holds. With drops and a delay
below it the loop runs, and reports every miss.
"""

from __future__ import annotations

import time

import pytest
from _reliability import StateLog, figure, is_mode, launch_with_env

from grasp_hal.hal.messages import Mode

WATCHDOG_TICKS = 5


def test_commands_delayed_beyond_the_watchdog_hold_the_arm(tmp_path):
    stack = launch_with_env(
        tmp_path, {"GRASP_HAL_FAULT_COMMAND_DELAY_MS": "30"}, "--clock", "realtime", "--nice", "-10"
    )
    try:
        c = stack.client()
        log = StateLog(c.session)
        holds = []
        for _ in range(5):
            n0 = len(log)
            c.arm()
            _, held = log.wait(is_mode(Mode.HOLD), timeout=5, start=n0)
            holds.append(held.state.reason)
            assert c.driver_status()["lifecycle"] != "active"  # the HAL driver kept its brake
        status = c.driver_status()
        log.close()
        inj = status["fault_injection"]
        figure(
            "commands delayed 30 ms (> 10 ms watchdog)",
            f"{status['applied']} applied, {inj['delayed']} delivered late; "
            f"5/5 arms -> HOLD ({holds[0]!r})",
            "realtime 500 Hz",
        )
        assert all(h.startswith("watchdog: no command for") for h in holds), holds
        assert status["applied"] == 0 and status["max_age_ticks"] == 0, status
    finally:
        stack.stop()


def test_commands_growing_older_are_refused_past_the_watchdog(tmp_path):
    """A queue building up: each command comes a tick after the previous one, so
    the watchdog alone would never trip; the age check refuses them."""
    stack = launch_with_env(
        tmp_path,
        {"GRASP_HAL_FAULT_COMMAND_DELAY_RAMP_MS": "4"},
        "--clock", "realtime", "--nice", "-10",
    )
    try:
        c = stack.client()
        log = StateLog(c.session)
        c.arm()
        deadline = time.monotonic() + 15
        spontaneous, too_old_before = 0, 0
        while True:
            assert time.monotonic() < deadline, c.driver_status()
            time.sleep(0.02)
            if log.latest().state.mode == Mode.ACTIVE:
                continue
            status = c.driver_status()
            if (status["too_old"] > too_old_before
                    and status["fault_injection"]["delay_now_ms"] > 8.0):
                break  # refused for the injected delay, not a scheduling hiccup
            # a late tick on a loaded machine (a hold, or one command refused as too
            # old long before the ramp reaches the watchdog): re-arm, go on
            spontaneous += 1
            too_old_before = status["too_old"]
            c.arm()
        held = log.latest().state
        log.close()
        inj = status["fault_injection"]
        figure(
            "commands growing older (delay ramp 4 ms/s)",
            f"{status['too_old']} refused as older than {WATCHDOG_TICKS} ticks, then HOLD "
            f"({held.reason!r}) at a delay of {inj['delay_now_ms']:.1f} ms; oldest applied "
            f"{status['max_age_ticks']} ticks; {spontaneous} earlier holds on the loaded machine",
            "realtime 500 Hz",
        )
        assert held.mode == Mode.HOLD and held.reason.startswith("watchdog"), held
        assert status["max_age_ticks"] <= WATCHDOG_TICKS, status
        assert 8.0 < inj["delay_now_ms"] < 20.0, inj  # refused soon after the delay passed 10 ms
    finally:
        stack.stop()


def test_dropped_and_delayed_commands_are_counted_and_never_applied_stale(tmp_path):
    env = {
        "GRASP_HAL_FAULT_COMMAND_DROP": "0.2",
        "GRASP_HAL_FAULT_COMMAND_DELAY_MS": "2",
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
            "commands dropped 20 % + delayed 2 ms",
            f"{dropped}/{seen} dropped, {status['missed']} missed ticks of {status['ticks']} "
            f"(state.missed {states[-1].state.missed}), applied {status['applied']}, "
            f"oldest applied {status['max_age_ticks']} ticks (limit {WATCHDOG_TICKS}), "
            f"{status['too_old']} too old refused, {rearms} watchdog holds in 3 s",
            "realtime 500 Hz",
        )
        assert 0.12 < dropped / seen < 0.28, (dropped, seen)
        assert status["missed"] >= 0.5 * dropped, status  # every dropped command is a missed tick
        assert states[-1].state.missed > 0  # the state reports them too
        assert 0 < status["max_age_ticks"] <= WATCHDOG_TICKS, status
        assert status["applied"] > 0, status
        assert all(h.startswith("watchdog") for h in holds), holds
    finally:
        stack.stop()


@pytest.fixture(autouse=True)
def _no_leak(monkeypatch):
    for k in ("DROP", "DELAY_MS", "DELAY_RAMP_MS"):
        k = f"GRASP_HAL_FAULT_COMMAND_{k}"
        monkeypatch.delenv(k, raising=False)


def _launch(tmp_path, env: dict[str, str]) -> tuple[dict, dict]:
    tmp_path.mkdir(parents=True, exist_ok=True)
    stack = launch_with_env(tmp_path, env, "--clock", "lockstep")
    try:
        c = stack.client()
        c.reset(object="pipe", seed=3)
        reply = c.run("launch", {}, timeout=120)
        return reply, c.driver_status()
    finally:
        stack.stop()


def test_lockstep_survives_dropped_commands_and_stays_deterministic(tmp_path):
    """In lockstep the driver waits for each command; a lost one (Zenoh drops
    under congestion) used to stall the pair until the controller declared the
    driver lost. The driver now asks again with the same state after
    lockstep_resend_s and the controller answers it from its cache, so the
    launch to the hover pose is the same motion, tick for tick, with 3 % of the
    commands dropped."""
    clean, _ = _launch(tmp_path / "clean", {})
    lossy, status = _launch(tmp_path / "lossy", {"GRASP_HAL_FAULT_COMMAND_DROP": "0.03", "GRASP_HAL_FAULT_SEED": "3"})
    dropped = status["fault_injection"]["dropped"]
    figure("lockstep, 3 % of commands dropped",
           f"{dropped} dropped, {status['lockstep_resent']} states re-sent, {status['lockstep_missed']} ticks "
           f"missed; launch {lossy['success']} in {lossy['duration_s']:.3f} s (clean {clean['duration_s']:.3f} s)",
           "lockstep")
    assert clean["success"], clean
    assert dropped > 10, status
    # (a re-send may also answer a slow reply, and a duplicate answer may stand in for a dropped one)
    assert status["lockstep_resent"] > 0 and status["lockstep_missed"] == 0, status
    assert lossy["success"] == clean["success"] and lossy["duration_s"] == clean["duration_s"]
    assert lossy["metrics"] == clean["metrics"]
