"""Process supervision: a killed controller, a driver without hardware, clean stops."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

import pytest
from _service_stack import ROOT, launch, wait_gone

from grasp_hal.hal.driver import DRIVERS, register_driver
from grasp_hal.hal.errors import ConfigurationError
from grasp_hal.hal.messages import Mode
from grasp_hal.services.client import ServiceError
from grasp_hal.services.driver_config import DriverNodeConfig, DriverSettings, build_driver
from grasp_hal.services.zenoh_config import free_port


def test_killing_the_controller_holds_the_driver_and_it_is_restarted(fresh_stack):
    c = fresh_stack.client()
    assert c.arm()["mode"] == "active"
    assert c.wait_state(lambda s: s.mode == Mode.ACTIVE, timeout=5)
    old = c.health()["processes"]["controller"]
    os.kill(old["pid"], signal.SIGKILL)
    held = c.wait_state(lambda s: s.mode == Mode.HOLD, timeout=5)
    assert "controller" in held.reason or "watchdog" in held.reason, held.reason
    deadline = time.monotonic() + 30
    while True:
        new = c.health()["processes"]["controller"]
        if new["pid"] != old["pid"] and new["alive"] and new["running"]:
            break
        assert time.monotonic() < deadline, new
        time.sleep(0.1)
    assert new["restarts"] == 1
    assert "controller" in c.alive()
    deadline = time.monotonic() + 10
    while c.controller_status()["states"] == 0:  # the new controller is in the loop
        assert time.monotonic() < deadline
        time.sleep(0.05)
    # the driver stays in HOLD until an explicit re-arm; then the new controller works
    time.sleep(0.2)
    assert c.wait_state(lambda s: True).mode == Mode.HOLD
    assert c.arm()["mode"] == "active"
    reply = c.run("hand", params={"inner": [1.0, 1.0, 1.0]}, timeout=60)
    assert reply["success"] is True, reply
    fresh_stack.ready["pids"]["controller"] = new["pid"]  # so teardown checks the new one


def test_launch_with_barrett_and_no_hardware_fails_fast_naming_the_can_interface():
    t0 = time.monotonic()
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "grasp_hal",
            "launch",
            "--driver",
            "barrett",
            "--listen",
            f"tcp/127.0.0.1:{free_port()}",
        ],
        capture_output=True,
        text=True,
        timeout=30,
        cwd=ROOT,
        stdin=subprocess.DEVNULL,
    )
    elapsed = time.monotonic() - t0
    assert out.returncode == 3, out.stderr
    assert elapsed < 10.0
    assert "CAN interface 'can0'" in out.stderr, out.stderr
    assert "ip link set can0 up" in out.stderr  # the message says how to fix it


def test_a_driver_module_that_cannot_be_imported_gives_a_clear_error():
    register_driver("ghost", "grasp_hal.drivers.no_such_driver:GhostDriver")
    try:
        with pytest.raises(
            ConfigurationError, match=r"driver 'ghost': its module cannot be imported"
        ):
            build_driver(DriverNodeConfig(driver=DriverSettings(name="ghost")))
    finally:
        DRIVERS.pop("ghost")
    with pytest.raises(
        ConfigurationError, match=r"unknown driver 'nope'; available: \['barrett', 'sim'"
    ):
        build_driver(DriverNodeConfig(driver=DriverSettings(name="nope")))


def test_sigterm_stops_every_process(fresh_stack):
    pids = dict(fresh_stack.pids)
    c = fresh_stack.client()
    assert {p["pid"] for p in c.health()["processes"].values()} == set(pids.values())
    c.close()
    fresh_stack.clients.clear()
    t0 = time.monotonic()
    fresh_stack.proc.send_signal(signal.SIGTERM)
    assert fresh_stack.proc.wait(20) == 0
    assert time.monotonic() - t0 < 10
    assert wait_gone(list(pids.values()), 5.0) == [], pids
    assert "supervisor stopped" in fresh_stack.stderr()


def test_children_stop_when_the_supervisor_is_killed(fresh_stack):
    c = fresh_stack.client()
    c.arm()
    children = [fresh_stack.ready["pids"]["driver"], fresh_stack.ready["pids"]["controller"]]
    c.close()
    fresh_stack.clients.clear()
    os.kill(fresh_stack.proc.pid, signal.SIGKILL)
    fresh_stack.proc.wait(5)
    # the driver holds the arm, then both exit on their own
    assert wait_gone(children, 10.0) == [], children
    err = fresh_stack.stderr()
    assert "supervisor lost" in err


def test_a_hung_controller_trips_the_realtime_watchdog(tmp_path):
    stack = launch(tmp_path, "--clock", "realtime")
    try:
        c = stack.client()
        pid = stack.ready["pids"]["controller"]
        c.arm()
        os.kill(pid, signal.SIGSTOP)  # hung: its liveliness token stays, only the watchdog sees it
        try:
            held = c.wait_state(lambda s: s.mode == Mode.HOLD, timeout=5)
            assert held.reason.startswith("watchdog: no command for "), held.reason
        finally:
            os.kill(pid, signal.SIGCONT)
        time.sleep(0.3)  # commands flow again, yet the driver stays in HOLD until re-armed
        assert c.wait_state(lambda s: True).mode == Mode.HOLD
        assert c.health()["processes"]["controller"]["pid"] == pid
        assert c.arm()["mode"] == "active"
    finally:
        stack.stop()


def test_a_lost_driver_aborts_the_goal_with_an_error_reply_within_200_ms(fresh_stack):
    c = fresh_stack.client()
    result: dict = {}

    def run() -> None:
        with fresh_stack.client() as c1:
            try:
                result["reply"] = c1.run(
                    "hand", params={"inner": [2.0] * 3, "speed": 0.05}, timeout=30
                )
            except ServiceError as exc:
                result["error"] = exc
            result["at"] = time.monotonic()

    t = threading.Thread(target=run)
    t.start()
    deadline = time.monotonic() + 10
    while not c.controller_status()["busy"]:
        assert time.monotonic() < deadline
        time.sleep(0.02)
    time.sleep(0.2)
    killed_at = time.monotonic()
    os.kill(fresh_stack.ready["pids"]["driver"], signal.SIGKILL)
    t.join(10)
    assert "error" in result, result
    assert result["error"].code == "driver_lost", result["error"].body
    assert result["at"] - killed_at < 0.2
    assert result["error"].body["result"]["stage"] == "aborted"


def test_demo_picks_and_places_through_the_service():
    """The README's quick start: `grasp-hal demo` exits 0 only on a truth-scored success."""
    out = subprocess.run(
        [sys.executable, "-m", "grasp_hal", "demo", "--object", "pipe", "--seed", "0"],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=ROOT,
        stdin=subprocess.DEVNULL,
    )
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    # a summary a person reads: the outcome, each stage, the placement from the truth
    assert out.stdout.startswith("pick_and_place of the pipe (seed 0): succeeded"), out.stdout
    for stage in ("launch", "land", "grasp", "lift", "transport", "release"):
        assert f"  {stage} " in out.stdout, out.stdout
    assert "placed, from the simulator's truth" in out.stdout
    assert "WARNING" not in out.stderr, out.stderr[-3000:]  # a normal shutdown warns of nothing
