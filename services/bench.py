"""`grasp-hal bench loop`: the closed loop across processes, and a Zenoh floor.

The loop: a real stack (supervisor router, sim driver paced by the wall clock
at `rate`, controller stepping the engine), the driver armed so every command
is applied. The driver measures, per state, the time from publishing it to
receiving the command that answers it (state-to-command latency, which
includes the controller's decode + engine step + encode), and counts missed
cycles (ACTIVE ticks with no fresh command: the command arrived after the next
tick began, or never) and overruns (ticks that started late). A watchdog HOLD
during the run shows in `mode_at_end`.

The floor: in the same run, two bare processes in the same topology (peers
through a router) ping-pong a state-sized message at the same rate.

Roles ``python -m services.bench ping|pong`` are the floor's processes.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import threading
import time
from typing import Any

from services.stats import summarize
from services.zenoh_config import ZenohConfig, free_port, open_session

PING_KEY = "grasp/bench/ping"
PONG_KEY = "grasp/bench/pong"
PONG_ALIVE = "grasp/bench/alive/pong"


def sim_timing(rate: float) -> tuple[float, float]:
    """(control_period, timestep) of the sim for a loop at `rate` [Hz]."""
    period = 1.0 / rate
    substeps = max(1, math.ceil(period / 0.001 - 1e-9))
    return period, period / substeps


def run_loop(
    rate: float, seconds: float, child_mode: str = "peer", nice: int = 0
) -> dict[str, Any]:
    from services.client import Client
    from services.supervisor import Supervisor, SupervisorConfig

    period, timestep = sim_timing(rate)
    ep = f"tcp/127.0.0.1:{free_port()}"
    cfg = SupervisorConfig(
        listen=(ep,),
        clock="realtime",
        child_mode=child_mode,
        log_level="WARNING",
        driver_config={"control_period": period, "timestep": timestep},
        watchdog_ms=max(10.0, 5 * period * 1e3),
        nice=nice,
    )
    sup = Supervisor(cfg)
    try:
        sup.start()
        with Client([ep]) as c:
            c.arm()
            time.sleep(0.5)
            c.driver_status(reset_stats=True)
            c.controller_status(reset_stats=True)
            time.sleep(seconds)
            st = c.driver_status()
            cs = c.controller_status()
            health = c.health()
    finally:
        sup.stop()
    ticks = int(st["ticks"])
    active = int(st["applied"]) + int(st["missed"])  # ticks while ACTIVE
    return {
        "rate_hz": rate,
        "seconds": seconds,
        "nice": nice,
        "topology": f"driver and controller as {child_mode}s via a router",
        "cycles": ticks,
        "expected_cycles": int(round(rate * seconds)),
        "active_cycles": active,
        "missed_cycles": int(st["missed"]),
        "missed_pct": round(100.0 * st["missed"] / max(active, 1), 3),
        "overruns": int(st["overruns"]),
        "mode_at_end": st["mode"],
        "reason_at_end": st["reason"],
        "state_to_command_us": st["latency_us"],
        "driver_tick_us": st["tick_us"],
        "controller_step_us": cs["step_us"],
        "controller_skipped_states": cs["skipped"],
        "commands_dropped": st["dropped"],
        "controller_restarts": health["processes"]["controller"]["restarts"],
    }


def run_pingpong(rate: float, seconds: float, size: int = 480, nice: int = 0) -> dict[str, Any]:
    ep = f"tcp/127.0.0.1:{free_port()}"
    env = dict(os.environ)
    from services.supervisor import PROJECT_ROOT

    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(PROJECT_ROOT), env.get("PYTHONPATH")) if p)
    with open_session(ZenohConfig(mode="router", listen=(ep,), connect=())):
        base = [sys.executable, "-m", "services.bench", "--connect", ep, "--nice", str(nice)]
        pong = subprocess.Popen([*base, "pong"], env=env)
        try:
            out = subprocess.run(
                [
                    *base,
                    "ping",
                    "--rate",
                    str(rate),
                    "--seconds",
                    str(seconds),
                    "--size",
                    str(size),
                ],
                env=env,
                capture_output=True,
                text=True,
                timeout=seconds + 60,
            )
        finally:
            pong.terminate()
            pong.wait(10)
    if out.returncode != 0:
        return {"error": out.stderr[-2000:]}
    return json.loads(out.stdout.strip().splitlines()[-1])


def bench_loop(
    rate: float, seconds: float, child_mode: str = "peer", nice: int = 0
) -> dict[str, Any]:
    loop = run_loop(rate, seconds, child_mode, nice)
    floor = run_pingpong(rate, seconds, nice=nice)
    return {"loop": loop, "zenoh_pingpong": floor}


# -------------------------------------------------------- ping/pong processes


def _peer(connect: str) -> ZenohConfig:
    return ZenohConfig(mode="peer", listen=("tcp/127.0.0.1:0",), connect=(connect,))


def pong(connect: str) -> int:
    import signal

    import zenoh

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    with open_session(_peer(connect)) as s:
        pub = s.declare_publisher(PONG_KEY, express=True, priority=zenoh.Priority.REAL_TIME)
        reply = b"c" * 260  # a command's size
        sub = s.declare_subscriber(
            PING_KEY, lambda smp: pub.put(smp.payload.to_bytes()[:8] + reply)
        )
        tok = s.liveliness().declare_token(PONG_ALIVE)
        stop.wait()
        del sub, tok
    return 0


def ping(connect: str, rate: float, seconds: float, size: int) -> int:
    import zenoh

    got = threading.Event()
    expect = [0]
    arrived: list[float] = []

    def on_pong(smp: zenoh.Sample) -> None:
        if int.from_bytes(smp.payload.to_bytes()[:8], "little") == expect[0]:
            arrived.append(time.perf_counter())
            got.set()

    with open_session(_peer(connect)) as s:
        sub = s.declare_subscriber(PONG_KEY, on_pong)
        pub = s.declare_publisher(PING_KEY, express=True, priority=zenoh.Priority.REAL_TIME)
        deadline = time.monotonic() + 20
        while not any(r.ok for r in s.liveliness().get(PONG_ALIVE, timeout=1.0)):
            if time.monotonic() > deadline:
                print("pong did not appear", file=sys.stderr)
                return 1
            time.sleep(0.05)
        time.sleep(0.3)
        period = 1.0 / rate
        n = int(rate * (seconds + 0.5))
        rtt: list[float] = []
        lost = 0
        pad = b"s" * max(0, size - 8)
        nxt = time.perf_counter()
        for i in range(n):
            got.clear()
            expect[0] = i
            arrived.clear()
            t0 = time.perf_counter()
            pub.put(i.to_bytes(8, "little") + pad)
            if got.wait(period) and arrived:
                if i >= int(rate * 0.5):  # after half a second of warm-up
                    rtt.append(arrived[0] - t0)
            elif i >= int(rate * 0.5):
                lost += 1
            nxt += period
            d = nxt - time.perf_counter()
            if d > 0:
                time.sleep(d)
        del sub
    print(
        json.dumps(
            {
                "rate_hz": rate,
                "seconds": seconds,
                "size": size,
                "lost": lost,
                "topology": "two peers via a router (direct peer link by gossip)",
                "rtt_us": summarize(rtt, 1e6),
            }
        )
    )
    return 0


def entry(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m services.bench")
    ap.add_argument("--connect", required=True)
    ap.add_argument("--nice", type=int, default=0)
    sub = ap.add_subparsers(dest="role", required=True)
    sub.add_parser("pong")
    p = sub.add_parser("ping")
    p.add_argument("--rate", type=float, default=500.0)
    p.add_argument("--seconds", type=float, default=5.0)
    p.add_argument("--size", type=int, default=480)
    args = ap.parse_args(argv)
    if args.nice:
        os.nice(args.nice)
    if args.role == "pong":
        return pong(args.connect)
    return ping(args.connect, args.rate, args.seconds, args.size)


if __name__ == "__main__":
    sys.exit(entry())
