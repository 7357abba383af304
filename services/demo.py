"""`grasp-hal demo`: a lockstep stack on a free port, one pick-and-place through the
same remote query path a user takes (sim/reset, then primitive/pick_and_place)."""

from __future__ import annotations

import json
import sys
import time
from typing import Any

from grasp_hal.hal.strain import STRAIN_LIMIT
from grasp_hal.runtime.core_config import CoreSettings
from grasp_hal.services.child_processes import StartError
from grasp_hal.services.client import Client, ServiceError
from grasp_hal.services.driver_config import DriverSettings
from grasp_hal.services.supervisor import Supervisor
from grasp_hal.services.supervisor_config import SupervisorConfig
from grasp_hal.services.zenoh_config import free_port


def main(
    object_name: str = "pipe",
    seed: int = 0,
    timeout: float = 300.0,
    clock: str = "lockstep",
    primitive: str = "pick_and_place",
    params: dict[str, Any] | None = None,
    video: str | None = None,
    command_latency: float | None = None,
    latency_jitter: float = 0.0,
    controller_rate: float | None = None,
    watchdog: float | None = None,
    as_json: bool = False,
    driver: str = "sim",
    driver_config: dict[str, Any] | None = None,
) -> int:
    """0 when the primitive succeeds, 1 when it fails, 2 when the stack did not come up.

    `driver` and `driver_config`: the driver to run it through (the sim's with the
    object in its scene by default; ``barrett`` on the emulator's bus runs trials too)."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    config = SupervisorConfig(
        listen=(ep,), log_level="WARNING",
        driver=DriverSettings(
            name=driver, config={"object": object_name} if driver_config is None else driver_config,
            core=CoreSettings(clock=clock, watchdog=watchdog, command_latency=command_latency,
                              latency_jitter=latency_jitter, controller_rate=controller_rate),
        ),
    )
    sup = Supervisor(config)
    try:
        try:
            sup.start()
        except StartError as exc:
            print(f"grasp-hal demo: {exc}", file=sys.stderr)
            return 2
        print(
            f"demo: stack up on {ep} ({clock}, driver {driver}); resetting a trial: {object_name}, seed {seed}",
            file=sys.stderr,
        )
        with Client([ep]) as c:
            trial = c.reset(object=object_name, seed=seed)
            true, seen = _fmt(trial["true"]["pos"]), _fmt(trial["perceived"]["pos"])
            print(f"demo: object at {true} (perceived {seen})", file=sys.stderr)
            if video:
                c.query(c.keys.sim_video, {"path": video}, timeout=10.0)
            t0 = time.monotonic()
            try:
                reply = c.run(primitive, params=params, timeout=timeout)
            except ServiceError as exc:
                print(json.dumps(exc.body, indent=2) if as_json else f"demo: {exc.code}: {exc.message}")
                return 1
            finally:
                if video:
                    frames = c.query(c.keys.sim_video, {"stop": True}, timeout=60.0).get("frames")
                    print(f"demo: wrote {frames} frames to {video}", file=sys.stderr)
            reply["wall_clock_s"] = round(time.monotonic() - t0, 2)
            placed = True
            if primitive == "pick_and_place":
                # scored from the simulator's truth, which the controller never saw
                after = c.object_pose()
                moved = [a - b for a, b in zip(after["pos"], trial["true"]["pos"], strict=True)]
                offset = (params or {}).get("offset", [0.0, 0.12, 0.0])
                err = ((moved[0] - offset[0]) ** 2 + (moved[1] - offset[1]) ** 2) ** 0.5
                placed = err < 0.05 and abs(moved[2]) < 0.02
                reply["truth"] = {"object_moved_m": moved, "placement_error_m": err, "placed": placed}
            print(json.dumps(reply, indent=2) if as_json else summary(object_name, seed, reply))
            return 0 if reply.get("success") and placed else 1
    finally:
        sup.stop()


def summary(object_name: str, seed: int, reply: dict[str, Any]) -> str:
    """A few lines a person reads: each stage's outcome and duration, the lift, the placement."""
    m = reply.get("metrics", {}) or {}
    lines = [f"{reply.get('primitive', 'primitive')} of the {object_name} (seed {seed}): "
             f"{'succeeded' if reply.get('success') else 'failed'}"
             + ("" if reply.get("success") else f" in {reply.get('stage')}: {reply.get('reason')}")]
    for name, st in (m.get("stages") or {}).items():
        if isinstance(st, dict):
            ok = "ok  " if st.get("success") else "FAIL"
            took = float(st.get("duration_s", 0.0))
            lines.append(f"  {name:10s} {ok} {took:5.2f} s  {st.get('reason', '')}".rstrip())
    if m.get("lift_height_m") is not None:
        lines.append(f"  lifted {100 * float(m['lift_height_m']):.1f} cm; largest strain change "
                     f"{max(m.get('max_strain_delta', [0])):.0f} counts (limit {STRAIN_LIMIT:.0f})")
    truth = reply.get("truth")
    if truth:
        lines.append(f"  put down {100 * truth['placement_error_m']:.1f} cm from the target "
                     f"({'placed' if truth['placed'] else 'NOT placed'}, from the simulator's truth)")
    lines.append(f"  {reply.get('duration_s', 0.0):.1f} s of robot time in {reply.get('wall_clock_s', 0.0):.1f} s "
                 "(--json prints the whole reply)")
    return "\n".join(lines)


def _fmt(v: list[float]) -> str:
    return "[" + ", ".join(f"{x:.3f}" for x in v) + "]"
