"""The Barrett driver through the service: on the emulated WAM it runs trials, on a
real bus it refuses them. Real processes on loopback, a free port each."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest
from _service_stack import ROOT, launch

from grasp_hal.services.client import Client, ServiceError
from grasp_hal.services.zenoh_config import free_port

#: A noisy emulated bus: a malformed reply reaches the driver every 25 cycles.
NOISY = {"can_bus_options": {"noise_every": 25}}


def test_a_noisy_emulated_bus_runs_a_trial_and_its_bad_frames_are_counted_and_logged(tmp_path: Path) -> None:
    stack = launch(tmp_path, "--driver", "barrett", "--bus", "emulator", "--clock", "lockstep",
                   "--object", "maglite", "--driver-config", json.dumps(NOISY))
    try:
        c = stack.client()
        trial = c.reset(object="maglite", seed=3)
        pose = c.object_pose()
        assert pose["pos"] == pytest.approx(trial["true"]["pos"], abs=1e-6)
        # a bad trial is refused naming the field, and changes nothing
        with pytest.raises(ServiceError, match="position") as bad:
            c.reset(object="maglite", position=[5.0, 0.0])
        assert bad.value.code == "bad_request"
        assert c.object_pose()["pos"] == pytest.approx(pose["pos"], abs=1e-6)
        # the emulated driver has trials, not the sim's fault injection: refused, clearly
        with pytest.raises(ServiceError, match="has no sensor fault injection") as refused:
            c.query(c.keys.sim_fault, {"name": "ft_frozen"})
        assert refused.value.code == "unsupported"
        reply = c.run("hand", {"inner": [1.0, 1.0, 1.0]}, timeout=120)
        assert reply["success"], reply
        st = c.driver_status()
        device = st["device"]
        assert device["bus"].startswith("emulator") and device["cycles"] > 100
        # every 25th cycle's noise since the reset: counted, and the driver ran on
        assert device["bad_frames"] >= device["cycles"] // 25 - 1 > 0
        assert st["mode"] == "active" and st["lifecycle"] == "active", st
        assert stack.proc.poll() is None
        log = stack.stderr()
        assert "did not decode" in log and "Traceback" not in log
    finally:
        stack.stop()


def test_a_real_bus_refuses_the_simulators_requests_naming_the_bus(tmp_path: Path) -> None:
    ep = f"tcp/127.0.0.1:{free_port()}"
    channel = f"wam-test-{uuid.uuid4().hex[:8]}"
    config = {
        # replies come from the emulator's thread, not in lockstep: on a loaded machine
        # allow them the whole period and the pucks 5 s of silence
        "driver": {"name": "barrett", "config": {"can_backend": "virtual", "can_interface": channel,
                                                 "reply_timeout": 0.002, "max_silence": 5.0}},
        "zenoh": {"mode": "peer", "listen": [ep], "connect": []},
    }
    err = tmp_path / "driver.stderr"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))
    with open(err, "w") as fh:
        proc = subprocess.Popen(
            [sys.executable, str(Path(__file__).with_name("_virtual_adapter_driver.py")), channel,
             "--json", json.dumps(config)],
            stdin=subprocess.DEVNULL, stdout=fh, stderr=fh, env=env, cwd=ROOT, start_new_session=True,
        )
    try:
        with Client(connect=[ep], connect_timeout=20.0) as c:
            deadline = time.monotonic() + 60
            while True:
                try:
                    st = c.driver_status(timeout=2.0)
                    break
                except ServiceError:
                    assert proc.poll() is None and time.monotonic() < deadline, err.read_text()[-2000:]
                    time.sleep(0.2)
            assert st["device"]["bus"] == f"virtual channel {channel!r}"
            assert st["command_latency"] == 0.0  # a real robot's latency is real, not modelled
            before = (st["mode"], st["reason"])
            for key, request in ((c.keys.sim_reset, {"object": "maglite"}), (c.keys.sim_object_pose, {}),
                                 (c.keys.sim_fault, {"name": "ft_nan"}), (c.keys.sim_video, {"path": "a.mp4"})):
                with pytest.raises(ServiceError) as refused:
                    c.query(key, request, timeout=5.0)
                name = key.removeprefix(c.keys.prefix + "/")
                assert refused.value.code == "unsupported"
                assert refused.value.message.startswith(f"{name}: refused: the barrett driver on virtual channel")
                assert "drives a real robot" in refused.value.message and "--bus emulator" in refused.value.message
            st = c.driver_status()
            assert (st["mode"], st["reason"]) == before  # refused: nothing changed
        assert proc.poll() is None
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(5)


@pytest.mark.slow
def test_the_demo_through_the_emulated_wam_exits_0() -> None:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))
    out = subprocess.run(
        [sys.executable, "-m", "grasp_hal", "demo", "--driver", "barrett", "--bus", "emulator",
         "--object", "maglite", "--json"],
        capture_output=True, text=True, timeout=600, cwd=ROOT, env=env,
    )
    assert out.returncode == 0, out.stderr[-3000:] + out.stdout[-3000:]
    reply = json.loads(out.stdout)
    assert reply["success"] and reply["truth"]["placed"]
    assert reply["truth"]["placement_error_m"] < 0.05
