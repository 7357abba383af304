"""Spread trials over whichever robots are alive, one worker thread per robot.

Each trial's seed depends only on (run seed, object, trial index), and each
robot runs in lockstep from a seeded reset, so results do not depend on how
many robots share the work.
"""

from __future__ import annotations

import queue
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

from evaluation.trials import TrialResult, TrialSpec, run_trial, trial_seed
from services.client import ServiceError, Unreachable

PAPER_ERROR = {"position_m": [0.01, 0.02], "orientation_deg": [5.0, 10.0]}


def plan(objects: Sequence[tuple[str, str | dict[str, Any]]], trials: int, seed: int,
         perception_error: dict[str, Any], baseline: bool,
         params: dict[str, Any] | None = None) -> list[TrialSpec]:
    specs = []
    for name, obj in objects:
        for i in range(trials):
            s = trial_seed(seed, name, i)
            specs.append(TrialSpec(obj, name, i, s, perception_error, False, params=params))
            if baseline:
                specs.append(TrialSpec(obj, name, i, s, perception_error, True))
    return specs


class Progress:
    """A one-line progress bar on stderr."""

    def __init__(self, total: int, stream: Any = sys.stderr) -> None:
        self.total, self.done, self.ok = total, 0, 0
        self.stream = stream
        self.t0 = time.monotonic()
        self.lock = threading.Lock()

    def step(self, success: bool) -> None:
        with self.lock:
            self.done += 1
            self.ok += int(success)
            width = 30
            fill = int(width * self.done / max(1, self.total))
            rate = self.done / max(1e-9, time.monotonic() - self.t0) * 60
            self.stream.write(f"\r[{'#' * fill}{'-' * (width - fill)}] {self.done}/{self.total} trials, "
                              f"{self.ok} succeeded, {rate:.1f} trials/min ")
            if self.done == self.total:
                self.stream.write("\n")
            self.stream.flush()


def robots_alive(session: Any) -> set[str]:
    """Robot ids whose driver, controller and supervisor all hold their liveliness token."""
    seen: dict[str, set[str]] = {}
    for r in session.liveliness().get("grasp/*/alive/*", timeout=1.0):
        if r.ok is not None:
            parts = str(r.ok.key_expr).split("/")
            if len(parts) == 4:
                seen.setdefault(parts[1], set()).add(parts[3])
    return {robot for robot, procs in seen.items() if {"driver", "controller", "supervisor"} <= procs}


def discover(client: Any, wait_for: int = 1, timeout: float = 30.0) -> list[str]:
    """Robot ids alive on the network the client is on; waits for `wait_for` of them."""
    deadline = time.monotonic() + timeout
    robots: list[str] = []
    while time.monotonic() < deadline:
        robots = sorted(robots_alive(client.session))
        if len(robots) >= wait_for:
            return robots
        time.sleep(0.2)
    return robots


def run_all(make_client: Callable[[str], Any], robots: Sequence[str], specs: Sequence[TrialSpec],
            progress: Progress | None = None, timeout: float = 180.0) -> list[TrialResult]:
    """Run `specs` on `robots`; a robot whose service fails is dropped and its trial re-queued."""
    work: queue.Queue[TrialSpec] = queue.Queue()
    for s in specs:
        work.put(s)
    results: list[TrialResult] = []
    lock = threading.Lock()
    errors: list[str] = []

    stop = threading.Event()

    def worker(robot: str) -> None:
        client = make_client(robot)
        try:
            while not stop.is_set():
                try:
                    spec = work.get_nowait()
                except queue.Empty:
                    return
                try:
                    res = run_trial(client, spec, robot, timeout=timeout)
                except Unreachable as exc:  # the robot is gone: give the trial to another
                    work.put(spec)
                    with lock:
                        errors.append(f"{robot}: {exc}")
                    return
                except ServiceError as exc:  # the robot refused this trial: a bug to report
                    with lock:
                        errors.append(f"{robot}: {exc}")
                    raise
                with lock:
                    results.append(res)
                if progress is not None:
                    progress.step(res.success)
        finally:
            client.close()

    threads = [threading.Thread(target=worker, args=(r,), daemon=True) for r in robots]
    for t in threads:
        t.start()
    try:
        _join(threads)
    except KeyboardInterrupt:  # keep what is done: finish the trials in flight, start no more
        stop.set()
        print(f"\neval: interrupted: finishing the {sum(t.is_alive() for t in threads)} trial(s) in flight "
              "(Ctrl-C again to abandon them)", file=sys.stderr)
        try:
            _join(threads)
        except KeyboardInterrupt:
            pass
    if not work.empty() and not stop.is_set():
        raise RuntimeError(f"{work.qsize()} trials left undone; robots failed: {errors}")
    return sorted(results, key=lambda r: (r.name, r.index, r.baseline))


def _join(threads: Sequence[threading.Thread]) -> None:
    for t in threads:
        while t.is_alive():
            t.join(0.2)  # in short waits, so Ctrl-C reaches the main thread at once
