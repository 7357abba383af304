"""Spread trials over whichever robots are alive, one worker thread per robot.

Each trial's seed depends only on (run seed, object, trial index), and each
robot runs in lockstep from a seeded reset, so results do not depend on how
many robots share the work.
"""

from __future__ import annotations

import math
import queue
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

from grasp_hal.evaluation.trials import TrialAbandoned, TrialResult, TrialSpec, run_trial, trial_seed
from grasp_hal.services.client import ServiceError, Unreachable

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

    stop = threading.Event()  # Ctrl-C: start no more trials
    abandon = threading.Event()  # Ctrl-C again: cancel those in flight, keep none of them
    # the workers' own bookkeeping, not Thread.is_alive/join: a join interrupted by
    # Ctrl-C can leave its thread marked finished while it runs on (CPython < 3.13,
    # gh-90882; "finishing the 0 trials in flight" while one was)
    running = set(robots)
    in_flight: set[str] = set()
    clients: dict[str, Any] = {}  # the workers' own: the abandon path cancels through them

    def worker(robot: str) -> None:
        try:
            client = make_client(robot)
        except BaseException:
            with lock:
                running.discard(robot)
            raise
        with lock:
            clients[robot] = client
        try:
            while not stop.is_set():
                try:
                    spec = work.get_nowait()
                except queue.Empty:
                    return
                with lock:
                    in_flight.add(robot)
                try:
                    res = run_trial(client, spec, robot, timeout=timeout, abandon=abandon)
                except TrialAbandoned:
                    return
                except Unreachable as exc:  # the robot is gone: give the trial to another
                    if abandon.is_set():
                        return  # its goal was cancelled under it
                    work.put(spec)
                    with lock:
                        errors.append(f"{robot}: {exc}")
                    return
                except ServiceError as exc:  # the robot refused this trial: a bug to report
                    if abandon.is_set():
                        return
                    with lock:
                        errors.append(f"{robot}: {exc}")
                    raise
                if abandon.is_set():
                    return  # cancelled half-way: not a trial
                with lock:
                    in_flight.discard(robot)
                    results.append(res)
                if progress is not None:
                    progress.step(res.success)
        finally:
            with lock:
                clients.pop(robot, None)
            client.close()
            with lock:
                running.discard(robot)
                in_flight.discard(robot)

    threads = [threading.Thread(target=worker, args=(r,), daemon=True) for r in robots]
    for t in threads:
        t.start()

    def wait(deadline: float = math.inf) -> None:
        while running and time.monotonic() < deadline:
            time.sleep(0.2)  # in short waits, so Ctrl-C reaches the main thread at once

    try:
        wait()
    except KeyboardInterrupt:  # keep what is done: finish the trials in flight, start no more
        stop.set()
        print(f"\neval: interrupted: finishing the {len(in_flight)} trial(s) in flight "
              "(Ctrl-C again to abandon them)", file=sys.stderr)
        try:
            wait()
        except KeyboardInterrupt:
            # cancel the goals in flight, so no worker is left inside a query when the
            # interpreter exits (a thread killed inside Zenoh aborts the process:
            # "FATAL: exception not rethrown"); the cancelled trials are not kept
            abandon.set()
            with lock:
                busy = sorted(in_flight)
            print(f"eval: abandoning the trial(s) in flight on {busy}: cancelling their goals",
                  file=sys.stderr)
            _abandon(lock, clients, in_flight, running, time.monotonic() + 10.0)
    if not work.empty() and not stop.is_set():
        raise RuntimeError(f"{work.qsize()} trials left undone; robots failed: {errors}")
    return sorted(results, key=lambda r: (r.name, r.index, r.baseline))


def _abandon(lock: threading.Lock, clients: dict[str, Any], in_flight: set[str], running: set[str],
             deadline: float) -> None:
    """Cancel the goals in flight, through the workers' own clients, once a second
    until every worker has returned (a goal may start after a first cancel: its
    reset was under way) or `deadline`; a further Ctrl-C does not stop it."""
    while running and time.monotonic() < deadline:
        try:
            with lock:
                targets = [(r, clients[r]) for r in sorted(in_flight) if r in clients]
            for robot, client in targets:
                try:
                    client.cancel(timeout=2.0)
                except Exception as exc:  # noqa: BLE001 - best effort on the way out
                    print(f"eval: could not cancel {robot}'s goal: {exc}", file=sys.stderr)
            end = min(deadline, time.monotonic() + 1.0)
            while running and time.monotonic() < end:
                time.sleep(0.1)
        except KeyboardInterrupt:
            print("eval: still cancelling the goals in flight", file=sys.stderr)

