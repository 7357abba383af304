"""Start K simulated robots (wam0..wamK-1: the sim driver, or the Barrett driver on
the emulated WAM), each its own stack of processes (`grasp-hal launch`), all meeting
on one Zenoh network."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Sequence


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Stacks:
    """`with Stacks(k) as st:` then connect clients to `st.endpoint`."""

    def __init__(self, k: int, clock: str = "lockstep", extra: Sequence[str] = (),
                 log: str | None = None, driver: Sequence[str] = ("--driver", "sim")) -> None:
        """`log`: a file for the processes' log lines (None: this process's stderr);
        `driver`: the driver's `grasp-hal launch` flags (``--driver``, ``--bus``)."""
        self.k = k
        self.driver = list(driver)
        self.log = log
        self.clock = clock
        self.extra = list(extra)
        self.port = free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.procs: list[subprocess.Popen[bytes]] = []
        self.robots = [f"wam{i}" for i in range(k)]

    def __enter__(self) -> Stacks:
        for i, robot in enumerate(self.robots):
            cmd = [sys.executable, "-m", "grasp_hal", "launch", *self.driver, "--robot", robot,
                   "--clock", self.clock, *self.extra]
            if i == 0:
                cmd += ["--listen", self.endpoint]
            else:
                cmd += ["--listen", f"tcp/127.0.0.1:{free_port()}", "--connect", self.endpoint]
            out = open(self.log, "ab") if self.log else None  # noqa: SIM115 - the child holds it
            try:
                self.procs.append(subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=out, stderr=out,
                                                   start_new_session=True))
            finally:
                if out is not None:
                    out.close()
            if i == 0:
                time.sleep(0.5)  # let the first router listen before the others connect
        return self

    def __exit__(self, *exc: object) -> None:
        for p in self.procs:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + 15
        for p in self.procs:
            try:
                p.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
