"""`grasp-hal launch`: the supervisor, driver and controller (and a recorder) until SIGINT/SIGTERM."""

from __future__ import annotations

import argparse
import json
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

from grasp_hal.services.commands.support import EXIT_ERROR, stop_on_signals
from grasp_hal.services.configs import (
    ConfigError,
    add_driver_arguments,
    add_latency_arguments,
    driver_config_of,
    load_json_arg,
)
from grasp_hal.services.keys import DEFAULT_ROBOT
from grasp_hal.services.zenoh_config import DEFAULT_ENDPOINT


def cmd_launch(args: argparse.Namespace) -> int:
    from grasp_hal.services.supervisor import SupervisorConfig, main

    driver_config = (
        load_json_arg(args.driver_config, "--driver-config") if args.driver_config else {}
    )
    try:
        driver_config = driver_config_of(args.driver, args.bus, driver_config, args.object)
    except ConfigError as exc:
        print(f"grasp-hal launch: {exc}", file=sys.stderr)
        return EXIT_ERROR
    extra: dict[str, Any] = {}
    if args.primitives:
        extra["primitives"] = args.primitives
    child_mode = args.child_mode
    zenoh_file = args.config
    if args.deploy:
        dep = load_deployment(args.deploy)
        zenoh_file = dep.get("router", zenoh_file)
        extra["child_config_files"] = {k: dep[k] for k in ("driver", "controller") if k in dep}
        child_mode = dep.get("child_mode", "client")
    recorder = None
    if args.record:
        listen = (args.listen or [DEFAULT_ENDPOINT])[0]
        from grasp_hal.services.zenoh_config import local_endpoints

        argv = [sys.executable, "-m", "grasp_hal.services.recorder", "--robot", args.robot, "--out", args.record,
                "--connect", local_endpoints([listen])[0]]
        if args.deploy and "recorder" in dep:
            argv += ["--config", dep["recorder"]]
        recorder = subprocess.Popen(argv, start_new_session=True)
    config = SupervisorConfig(
        robot=args.robot,
        driver=args.driver,
        driver_config=driver_config,
        clock=args.clock,
        listen=tuple(args.listen or [DEFAULT_ENDPOINT]),
        connect=tuple(args.connect or ()),
        zenoh_config_file=zenoh_file,
        child_mode=child_mode,
        watchdog_ms=args.watchdog_ms,
        controller_rate=args.controller_rate,
        command_latency=args.command_latency,
        latency_jitter=args.latency_jitter,
        log_level=args.log,
        nice=args.nice,
        **extra,
    )
    try:
        return main(config, stop_on_signals())
    finally:
        if recorder is not None:
            recorder.send_signal(signal.SIGTERM)
            try:
                recorder.wait(timeout=10)
            except subprocess.TimeoutExpired:
                recorder.kill()


def load_deployment(path: str) -> dict[str, Any]:
    """A deployment file: per-process Zenoh configs, paths relative to the file."""
    base = Path(path).resolve().parent
    try:
        dep = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"--deploy {path}: {exc}") from None
    if not isinstance(dep, dict):
        raise ValueError(f"--deploy {path}: expected a JSON object")
    allowed = {"router", "driver", "controller", "recorder", "client", "child_mode"}
    unknown = set(dep) - allowed
    if unknown:
        raise ValueError(f"--deploy {path}: unknown keys {sorted(unknown)}; allowed: {sorted(allowed)}")
    out: dict[str, Any] = {}
    for k, v in dep.items():
        if k == "child_mode":
            if v not in ("peer", "client"):
                raise ValueError(f"--deploy {path}: child_mode must be 'peer' or 'client'")
            out[k] = v
            continue
        f = (base / str(v)).resolve()
        if not f.is_file():
            raise ValueError(f"--deploy {path}: {k}: {f} is not a file")
        out[k] = str(f)
    return out


def add_commands(sub: Any) -> None:
    """The `launch` command, added to the `grasp-hal` sub-parsers `sub`."""

    p = sub.add_parser(
        "launch", help="run the supervisor, driver and controller until SIGINT/SIGTERM"
    )
    add_driver_arguments(p)
    p.add_argument("--driver-config", metavar="JSON", help="driver keyword config, JSON or @FILE")
    p.add_argument("--robot", default=DEFAULT_ROBOT)
    p.add_argument("--clock", choices=["realtime", "lockstep"], default="realtime")
    p.add_argument(
        "--listen",
        action="append",
        metavar="EP",
        help=f"router endpoint to listen on (default {DEFAULT_ENDPOINT}); repeatable",
    )
    p.add_argument("--connect", action="append", metavar="EP", help="further routers to connect to")
    p.add_argument("--config", metavar="FILE", help="JSON5 Zenoh config for every process")
    p.add_argument("--deploy", metavar="FILE",
                   help='deployment JSON: {"router": R.json5, "driver": D.json5, "controller": C.json5, '
                        '"child_mode": "client"} (paths relative to it), e.g. deploy/secure.json')
    p.add_argument("--record", metavar="FILE.mcap", help="record state, commands and events to MCAP")
    p.add_argument("--object", help="sim (or --bus emulator): object placed in the scene at start")
    p.add_argument("--watchdog-ms", type=float, default=None,
                   help="command watchdog [ms] (default 10 at the controller's default rate, plus the "
                        "controller's extra periods when it runs slower)")
    add_latency_arguments(p)
    p.add_argument(
        "--child-mode",
        choices=["peer", "client"],
        default="peer",
        help="Zenoh mode of driver and controller (default %(default)s)",
    )
    p.add_argument(
        "--primitives", metavar="MODULE:ATTR", help="primitive registry of the controller"
    )
    p.add_argument(
        "--nice", type=int, default=0, help="priority change of the children (root: -10)"
    )
    p.set_defaults(fn=cmd_launch)
