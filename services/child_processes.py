"""The supervisor's child processes: started as fresh programs, waited for, stopped (SIGTERM, then
SIGKILL), and restarted when they exit (a driver that cannot configure its hardware is not)."""

from __future__ import annotations

import logging
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from typing import Any

from grasp_hal.services.driver_config import EXIT_DRIVER

log = logging.getLogger("grasp.supervisor")

CHILDREN = ("driver", "controller")


class StartError(RuntimeError):
    """A child did not come up; `exit_code` is what the supervisor should exit with."""

    def __init__(self, message: str, exit_code: int = 1) -> None:
        super().__init__(message)
        self.exit_code = exit_code


@dataclass
class Child:
    name: str
    argv: list[str]
    proc: subprocess.Popen[bytes] | None = None
    started: float = 0.0
    restarts: int = 0
    restart_times: list[float] = field(default_factory=list)
    exit_code: int | None = None
    alive: bool = False  # liveliness token present
    token_lost_at: float | None = None
    gave_up: bool = False

    @property
    def running(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def info(self) -> dict[str, Any]:
        return {
            "pid": self.proc.pid if self.proc else None,
            "running": self.running,
            "alive": self.alive,
            "exit_code": self.exit_code,
            "restarts": self.restarts,
            "uptime_s": round(time.monotonic() - self.started, 3) if self.running else None,
            "gave_up": self.gave_up,
        }


class ChildProcesses:
    """The child handling of `Supervisor` (mixed in: it uses its config and its stop events)."""

    def _argv(self, module: str, config_json: str) -> list[str]:
        return [sys.executable, "-m", module, "--json", config_json, "--log", self.config.log_level]

    def _spawn(self, child: Child) -> None:
        # the children import grasp_hal as this process does (installed, or the
        # checkout on PYTHONPATH, which they inherit)
        child.proc = subprocess.Popen(child.argv, start_new_session=True)
        child.started = time.monotonic()
        child.exit_code = None
        child.token_lost_at = None
        log.info("%s started (pid %d)", child.name, child.proc.pid)

    def _wait_up(self, child: Child) -> None:
        deadline = time.monotonic() + self.config.start_timeout_s
        while not child.alive:
            assert child.proc is not None
            code = child.proc.poll()
            if code is not None:
                child.exit_code = code
                raise StartError(
                    f"{child.name} exited with code {code} while starting",
                    EXIT_DRIVER if code == EXIT_DRIVER else 1,
                )
            if self.abort.is_set():
                raise StartError("stopped while starting", 0)
            if time.monotonic() > deadline or self.stopping.is_set():
                raise StartError(
                    f"{child.name} did not come up within {self.config.start_timeout_s:g} s"
                )
            time.sleep(0.02)

    def _terminate(self, child: Child) -> None:
        p = child.proc
        if p is None:
            return
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
            try:
                p.wait(self.config.stop_timeout_s)
            except subprocess.TimeoutExpired:
                log.error(
                    "%s did not stop within %.0f s: killing it",
                    child.name,
                    self.config.stop_timeout_s,
                )
                p.kill()
                p.wait(5.0)
        child.exit_code = p.returncode
        log.info("%s stopped (exit %s)", child.name, p.returncode)

    def _check(self, child: Child) -> None:
        p = child.proc
        if p is None or child.gave_up or self.stopping.is_set():
            return
        code = p.poll()
        if code is None:
            if (
                child.token_lost_at is not None
                and time.monotonic() - child.token_lost_at > self.config.hung_s
            ):
                log.error(
                    "%s lost its token %.1f s ago but runs: killing it",
                    child.name,
                    self.config.hung_s,
                )
                p.kill()
            return
        if child.exit_code is None:
            child.exit_code = code
            log.error("%s exited with code %s", child.name, code)
        if child.name == "controller":
            self._hold_driver("controller exited")
            self._restart(child)
        elif child.name == "driver":
            if code == EXIT_DRIVER:  # could not configure (no bus): restarting would not help
                child.gave_up = True
                log.error("driver cannot configure its hardware: not restarting it")
            else:  # a fresh driver comes up IDLE: nothing moves until a re-arm
                self._restart(child)

    def _restart(self, child: Child) -> None:
        now = time.monotonic()
        child.restart_times = [
            t for t in child.restart_times if now - t < self.config.restart_window_s
        ]
        if len(child.restart_times) >= self.config.max_restarts:
            child.gave_up = True
            log.error(
                "%s: %d restarts within %.0f s: giving up",
                child.name,
                len(child.restart_times),
                self.config.restart_window_s,
            )
            return
        child.restart_times.append(now)
        child.restarts += 1
        child.alive = False
        self._spawn(child)

