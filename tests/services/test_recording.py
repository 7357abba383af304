"""MCAP recordings of a running stack: every state at the control rate, the
primitive events, and a file that survives a SIGKILL losing at most ~1 s."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import numpy as np
from _service_stack import launch, wait_gone

from grasp_hal.runtime.latency import DEFAULT_COMMAND_LATENCY
from grasp_hal.services.recorder import read, read_metadata


def _recorder_pid(out: Path) -> int | None:
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                cmd = (d / "cmdline").read_bytes().split(b"\0")
            except OSError:
                continue
            if b"grasp_hal.services.recorder" in cmd and str(out).encode() in cmd:
                return int(d.name)
    return None


def test_recording_holds_every_state_and_the_events(tmp_path):
    out = tmp_path / "run.mcap"
    # lockstep: the recording, not the loaded machine's realtime budget, is under test
    stack = launch(tmp_path, "--clock", "lockstep", "--record", str(out))
    try:
        c = stack.client()
        time.sleep(1.0)
        reply = c.run("hand", {"inner": [1.0, 1.0, 1.0], "spread": 0.5}, timeout=30)
        assert reply["success"], (reply["stage"], reply["reason"])
        time.sleep(0.5)
    finally:
        stack.stop()
    topics = read(out)
    states = [m for _, m in topics["state"]]
    seqs = np.array([s["seq"] for s in states])
    assert len(states) > 500
    gaps = np.diff(seqs)
    assert np.mean(gaps == 1) > 0.99, "the recorder must see (nearly) every state"
    t = np.array([s["t"] for s in states if s["mode"] == "active"])
    assert len(t) > 100
    period = np.median(np.diff(t))
    assert abs(period - 0.002) < 1e-6  # the 500 Hz control rate, in driver time
    events = [m for _, m in topics.get("events", [])]
    kinds = [(e.get("event"), e.get("primitive")) for e in events]
    assert ("started", "hand") in kinds and ("finished", "hand") in kinds
    finished = next(e for e in events if e.get("event") == "finished")
    assert finished.get("success") is True
    assert len(topics.get("command", [])) > 100
    # Foxglove's schemas beside the JSON: its joint states are the state topic's
    from mcap.reader import make_reader

    with open(out, "rb") as f:
        schemas = {s.name for s in make_reader(f).get_summary().schemas.values()}
    assert {"foxglove.JointStates", "foxglove.FrameTransforms"} <= schemas
    joints = topics["joint_states"]
    assert len(joints) == len(states)
    for (t_j, js), (t_s, st) in zip(joints[::50], topics["state"][::50], strict=True):
        assert t_j == t_s and [j["position"] for j in js["joints"][:7]] == st["arm"]["q"]
    palms = [m for _, m in topics["tf"] if m["transforms"][0]["child_frame_id"] == "hand/palm"]
    assert len(palms) == len(states)
    driver = read_metadata(out)["driver"]  # the recording names the loop it recorded
    assert driver["clock"] == "lockstep" and driver["command_latency"] == DEFAULT_COMMAND_LATENCY


def test_recording_survives_sigkill(tmp_path):
    out = tmp_path / "crash.mcap"
    stack = launch(tmp_path, "--clock", "realtime", "--record", str(out))
    pids = list(stack.pids.values())
    try:
        deadline = time.monotonic() + 10
        rec = None
        while rec is None and time.monotonic() < deadline:
            rec = _recorder_pid(out)
            time.sleep(0.1)
        assert rec is not None
        time.sleep(2.5)
        killed_at = time.time_ns()
        for pid in [rec, *pids]:  # everything dies at once: nobody closes the file
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        wait_gone([rec, *pids], 5)
    finally:
        stack.stop()
    topics = read(out)
    assert len(topics["state"]) > 500
    last = topics["state"][-1][0]
    lost_s = (killed_at - last) / 1e9
    print(f"recording: {len(topics['state'])} states kept, last {lost_s:.3f} s before the SIGKILL")
    assert lost_s < 1.1  # flushed every second
