"""`grasp-hal bench loop` and `grasp-hal bench lockstep`: the closed loop across
processes, each beside its floors measured in the same run.

`bench loop`:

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

`bench lockstep`: one whole pick-and-place on the lockstep clock through the
processes (the path `grasp-hal demo` and `grasp-hal eval` take), simulated
seconds per wall second; beside it, in the same run, the same trial in one
process without any transport (`run_in_process`: the Python and the physics
alone, the physics timed on its own) and a back-to-back Zenoh ping-pong (each
ping sent as its pong arrives, as a lockstep tick's state and command are).
Lockstep is serial, so a tick costs at least the physics plus one round trip:
`bounds` turns the floors into the best speed each would allow.

Roles ``python -m grasp_hal.services.bench ping|pong`` are the floor's processes.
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

from grasp_hal.runtime.core_config import CoreSettings, state_every
from grasp_hal.services.stats import summarize
from grasp_hal.services.zenoh_config import ZenohConfig, free_port, open_session

PING_KEY = "grasp/bench/ping"
PONG_KEY = "grasp/bench/pong"
PONG_ALIVE = "grasp/bench/alive/pong"


def sim_timing(rate: float) -> tuple[float, float]:
    """(control_period, timestep) of the sim for a loop at `rate` [Hz]."""
    period = 1.0 / rate
    substeps = max(1, math.ceil(period / 0.001 - 1e-9))
    return period, period / substeps


def run_loop(
    rate: float, seconds: float, child_mode: str = "peer", nice: int = 0,
    command_latency: float | None = None, latency_jitter: float = 0.0, controller_rate: float | None = None,
    watchdog: float | None = None,
) -> dict[str, Any]:
    from grasp_hal.services.client import Client
    from grasp_hal.services.driver_config import DriverSettings
    from grasp_hal.services.supervisor import Supervisor
    from grasp_hal.services.supervisor_config import SupervisorConfig

    period, timestep = sim_timing(rate)
    ep = f"tcp/127.0.0.1:{free_port()}"
    if watchdog is None:  # five periods, at least 10 ms, and the slower controller's periods
        watchdog = max(0.010, 5 * period) + (state_every(controller_rate, period) - 1) * period
    cfg = SupervisorConfig(
        listen=(ep,),
        child_mode=child_mode,
        log_level="WARNING",
        driver=DriverSettings(
            config={"control_period": period, "timestep": timestep},
            core=CoreSettings(clock="realtime", watchdog=watchdog, command_latency=command_latency,
                              latency_jitter=latency_jitter, controller_rate=controller_rate),
        ),
        nice=nice,
    )
    sup = Supervisor(cfg)
    try:
        sup.start()
        with Client([ep]) as c:
            rearmed = 0
            c.arm()
            time.sleep(0.5)
            # a watchdog HOLD while the processes warm up (a stall of the loaded machine)
            # would leave the whole window held, its missed cycles 0: arm again first
            while c.driver_status()["mode"] != "active" and rearmed < 3:
                rearmed += 1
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
        "active_pct": round(100.0 * active / max(ticks, 1), 2),
        "rearmed_before_window": rearmed,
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
    with open_session(ZenohConfig(mode="router", listen=(ep,), connect=())):
        base = [sys.executable, "-m", "grasp_hal.services.bench", "--connect", ep, "--nice", str(nice)]
        pong = subprocess.Popen([*base, "pong"])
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
    rate: float, seconds: float, child_mode: str = "peer", nice: int = 0,
    command_latency: float | None = None, latency_jitter: float = 0.0, controller_rate: float | None = None,
    watchdog: float | None = None,
) -> dict[str, Any]:
    loop = run_loop(rate, seconds, child_mode, nice, command_latency, latency_jitter, controller_rate, watchdog)
    floor = run_pingpong(rate, seconds, nice=nice)
    return {"loop": loop, "zenoh_pingpong": floor}


# ------------------------------------------------------------------ lockstep


def run_lockstep(object_name: str, seed: int, child_mode: str = "peer", nice: int = 0,
                 timeout: float = 600.0, command_latency: float | None = None,
                 latency_jitter: float = 0.0, controller_rate: float | None = None,
                 watchdog: float | None = None) -> dict[str, Any]:
    """One pick-and-place on the lockstep clock through the processes."""
    from grasp_hal.services.client import Client
    from grasp_hal.services.driver_config import DriverSettings
    from grasp_hal.services.supervisor import Supervisor
    from grasp_hal.services.supervisor_config import SupervisorConfig

    ep = f"tcp/127.0.0.1:{free_port()}"
    cfg = SupervisorConfig(
        listen=(ep,), child_mode=child_mode, log_level="WARNING", nice=nice,
        driver=DriverSettings(config={"object": object_name},
                              core=CoreSettings(clock="lockstep", watchdog=watchdog, command_latency=command_latency,
                                                latency_jitter=latency_jitter, controller_rate=controller_rate)),
    )
    sup = Supervisor(cfg)
    try:
        sup.start()
        with Client([ep]) as c:
            c.reset(object=object_name, seed=seed)
            c.driver_status(reset_stats=True)
            c.controller_status(reset_stats=True)
            t0 = time.perf_counter()
            reply = c.run("pick_and_place", timeout=timeout)
            wall = time.perf_counter() - t0
            st = c.driver_status()
            cs = c.controller_status()
    finally:
        sup.stop()
    sim_s = float(reply["duration_s"])
    ticks = int(st["ticks"])
    return {
        "topology": f"driver and controller as {child_mode}s via a router",
        "object": object_name,
        "seed": seed,
        "success": bool(reply.get("success")),
        "stage": reply.get("stage"),
        "simulated_s": round(sim_s, 3),
        "wall_s": round(wall, 3),
        "sim_s_per_wall_s": round(sim_s / wall, 3),
        "ticks": ticks,
        "wall_us_per_tick": round(wall / max(ticks, 1) * 1e6, 1),
        "driver_tick_us": st["tick_us"],
        "state_to_command_us": st["latency_us"],
        "controller_step_us": cs["step_us"],
        "lockstep_missed": st.get("lockstep_missed"),
        "command_latency_s": st.get("command_latency"),
        "latency_jitter": st.get("latency_jitter"),
        "controller_period_s": st.get("controller_period"),
    }


def run_in_process(object_name: str, seed: int, primitive: str = "pick_and_place",
                   command_latency: float | None = None, latency_jitter: float = 0.0,
                   controller_rate: float | None = None, watchdog: float | None = None) -> dict[str, Any]:
    """The same trial in one process, on the service's lockstep path without any
    transport (`sim_driver.loopback.Loopback`: the driver's `DriverCore`, the messages
    encoded and decoded, `Engine.step`, in the processes' order): the driver's side
    (publish, apply), the controller's side (answer) and the physics
    (`mujoco.mj_step`, inside the driver's side) timed apart, every period after the
    one that starts the goal."""
    import mujoco

    from grasp_hal.control.engine import Engine
    from grasp_hal.runtime.latency import DEFAULT_COMMAND_LATENCY
    from grasp_hal.services.loopback import Loopback, core_config
    from grasp_hal.sim_driver import driver as sim_driver_module
    from grasp_hal.sim_driver.driver import SimDriver

    latency = DEFAULT_COMMAND_LATENCY if command_latency is None else command_latency
    drv = SimDriver(object=object_name)
    lb = Loopback(drv, Engine(), core_config(drv.control_period, latency, latency_jitter, controller_rate, watchdog))
    lb.reset(object=object_name, seed=seed)
    pc = time.perf_counter
    physics = [0.0]
    mj_step = mujoco.mj_step

    def timed_step(m: Any, data: Any) -> None:
        t = pc()
        mj_step(m, data)
        physics[0] += pc() - t

    class _Mujoco:  # the sim driver's `mujoco`, its mj_step timed
        def __getattr__(self, name: str) -> Any:
            return timed_step if name == "mj_step" else getattr(mujoco, name)

    controller = [0.0]
    answer = lb.answer

    def timed_answer(payload: bytes) -> bytes:  # the controller's side: decode, step, encode
        t = pc()
        out = answer(payload)
        controller[0] += pc() - t
        return out

    lb.answer = timed_answer  # type: ignore[method-assign]
    ticks = 0
    goal = lb.start(primitive)
    controller[0] = 0.0
    sim_driver_module.mujoco = _Mujoco()  # type: ignore[assignment]
    try:
        t_start = pc()
        while (result := lb.engine.result(goal)) is None:
            lb.tick()
            ticks += 1
        wall = pc() - t_start
    finally:
        sim_driver_module.mujoco = mujoco
    controller_s = controller[0]
    driver_s = wall - controller_s
    return {
        "object": object_name,
        "seed": seed,
        "primitive": primitive,
        "success": bool(result["success"]),
        "stage": result["stage"],
        "simulated_s": round(result["duration_s"], 3),
        "ticks": ticks,
        "wall_s": round(wall, 3),
        "sim_s_per_wall_s": round(result["duration_s"] / wall, 2),
        "driver_us_per_tick": round(driver_s / ticks * 1e6, 1),
        "controller_us_per_tick": round(controller_s / ticks * 1e6, 1),
        "physics_us_per_tick": round(physics[0] / ticks * 1e6, 1),
        "control_period_s": lb.driver.control_period,
    }


def bench_lockstep(object_name: str = "hammer", seed: int = 1, child_mode: str = "peer",
                   nice: int = 0, pingpong_seconds: float = 10.0, command_latency: float | None = None,
                   latency_jitter: float = 0.0, controller_rate: float | None = None,
                   watchdog: float | None = None) -> dict[str, Any]:
    """`grasp-hal bench lockstep`: the service's lockstep speed beside its floors."""
    lock = run_lockstep(object_name, seed, child_mode, nice, command_latency=command_latency,
                        latency_jitter=latency_jitter, controller_rate=controller_rate, watchdog=watchdog)
    alone = run_in_process(object_name, seed, command_latency=command_latency, latency_jitter=latency_jitter,
                           controller_rate=controller_rate, watchdog=watchdog)
    floor = run_pingpong(0.0, pingpong_seconds, nice=nice)
    period_us = alone["control_period_s"] * 1e6
    rtt = (floor.get("rtt_us") or {}).get("p50")
    bounds: dict[str, Any] = {
        "target_sim_s_per_wall_s": 5.0,
        "tick_budget_us_for_target": round(period_us / 5.0, 1),
        "without_transport": alone["sim_s_per_wall_s"],
    }
    if rtt:
        phys = alone["physics_us_per_tick"]
        py = alone["driver_us_per_tick"] + alone["controller_us_per_tick"]
        bounds["physics_and_round_trip_only"] = round(period_us / (phys + rtt), 2)
        bounds["python_and_round_trip"] = round(period_us / (py + rtt), 2)
    return {"lockstep": lock, "in_process": alone, "zenoh_pingpong_back_to_back": floor,
            "bounds_sim_s_per_wall_s": bounds}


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
        # rate <= 0: back to back (the next ping as soon as its pong is in, for up
        # to a second), as the lockstep clock exchanges state and command
        back_to_back = rate <= 0
        period = 1.0 if back_to_back else 1.0 / rate
        rtt: list[float] = []
        lost = 0
        pad = b"s" * max(0, size - 8)
        start = nxt = time.perf_counter()
        warm_until, end = start + 0.5, start + 0.5 + seconds
        i = 0
        while True:
            got.clear()
            expect[0] = i
            arrived.clear()
            t0 = time.perf_counter()
            if t0 >= end:
                break
            pub.put(i.to_bytes(8, "little") + pad)
            if got.wait(period) and arrived:
                if t0 >= warm_until:  # after half a second of warm-up
                    rtt.append(arrived[0] - t0)
            elif t0 >= warm_until:
                lost += 1
            i += 1
            if back_to_back:
                continue
            nxt += period
            d = nxt - time.perf_counter()
            if d > 0:
                time.sleep(d)
        del sub
    print(
        json.dumps(
            {
                "rate_hz": rate if not back_to_back else "back to back",
                "seconds": seconds,
                "size": size,
                "exchanges": len(rtt),
                "lost": lost,
                "topology": "two peers via a router (direct peer link by gossip)",
                "rtt_us": summarize(rtt, 1e6),
            }
        )
    )
    return 0


def entry(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m grasp_hal.services.bench")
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
