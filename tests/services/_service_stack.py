"""Launch real stacks on loopback for the service tests, one free port each.

`grasp-hal launch` runs as a subprocess (the supervisor, which starts the
driver and the controller); `Stack.stop` sends SIGTERM, waits, then kills the
process group and any child left, so no test leaves a process behind.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from grasp_hal.services.client import Client
from grasp_hal.services.zenoh_config import free_port

ROOT = Path(__file__).resolve().parents[2]
READY_TIMEOUT = 60.0


def pid_gone(pid: int) -> bool:
    """True when `pid` no longer runs (absent, or a zombie nobody has reaped yet)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] == "Z"
    except OSError:
        return True


def wait_gone(pids: list[int], timeout: float) -> list[int]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        left = [p for p in pids if not pid_gone(p)]
        if not left:
            return []
        time.sleep(0.05)
    return [p for p in pids if not pid_gone(p)]


@dataclass
class Stack:
    proc: subprocess.Popen[str]
    endpoint: str
    ready: dict
    stderr_path: Path
    clients: list[Client] = field(default_factory=list)

    @property
    def pids(self) -> dict[str, int]:
        return {"supervisor": self.proc.pid, **self.ready["pids"]}

    def client(self) -> Client:
        c = Client(connect=[self.endpoint], connect_timeout=10.0)
        self.clients.append(c)
        return c

    def stderr(self) -> str:
        return self.stderr_path.read_text(errors="replace")

    def stop(self, timeout: float = 20.0) -> int | None:
        for c in self.clients:
            c.close()
        self.clients.clear()
        known = list(self.ready.get("pids", {}).values())
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(5)
        for pid in wait_gone(known, 5.0):  # never leave a child behind, whatever happened
            os.kill(pid, signal.SIGKILL)
        return self.proc.returncode


def launch(tmp_path: Path, *args: str, ready_timeout: float = READY_TIMEOUT) -> Stack:
    """Start `grasp-hal launch` on a free port and wait for its ready line."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    err_path = tmp_path / f"launch-{endpoint.rsplit(':', 1)[1]}.stderr"
    err = open(err_path, "w")  # noqa: SIM115 - the child writes it
    env = dict(
        os.environ,
        PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])),
    )
    proc = subprocess.Popen(
        [sys.executable, "-m", "grasp_hal", "launch", "--listen", endpoint, *args],
        stdout=subprocess.PIPE,
        stderr=err,
        stdin=subprocess.DEVNULL,
        text=True,
        cwd=ROOT,
        env=env,
        start_new_session=True,
    )
    err.close()
    lines: list[str] = []
    t = threading.Thread(target=lambda: lines.extend(iter(proc.stdout.readline, "")), daemon=True)  # type: ignore[union-attr]
    t.start()
    deadline = time.monotonic() + ready_timeout
    while time.monotonic() < deadline:
        for line in lines:
            if line.startswith("{") and '"ready"' in line:
                return Stack(proc, endpoint, json.loads(line), err_path)
        if proc.poll() is not None:
            break
        time.sleep(0.05)
    stack = Stack(proc, endpoint, {"pids": {}}, err_path)
    stack.stop()
    raise RuntimeError(
        f"launch did not become ready (exit {proc.returncode}):\n{stack.stderr()[-3000:]}"
    )
