"""`grasp-hal demo`: a lockstep sim stack, one trial's reset and pick and place, shut down."""

from __future__ import annotations

import argparse
import signal
import sys
from typing import Any

from grasp_hal.services.commands.support import EXIT_ERROR
from grasp_hal.services.configs import (
    ConfigError,
    add_driver_arguments,
    add_latency_arguments,
    driver_config_of,
    load_json_arg,
)


def cmd_demo(args: argparse.Namespace) -> int:
    from grasp_hal.services.demo import main

    def handler(signum: int, _frame: Any) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, handler)
    params = load_json_arg(args.params, "--params") if args.params else None
    try:
        driver_config = driver_config_of(args.driver, args.bus, None, args.object)
    except ConfigError as exc:
        print(f"grasp-hal demo: {exc}", file=sys.stderr)
        return EXIT_ERROR
    return main(
        driver=args.driver,
        driver_config=driver_config,
        object_name=args.object,
        seed=args.seed,
        timeout=args.timeout,
        clock=args.clock,
        primitive=args.primitive,
        params=params,
        video=args.video,
        command_latency=args.command_latency,
        latency_jitter=args.latency_jitter,
        controller_rate=args.controller_rate,
        watchdog=args.watchdog,
        as_json=args.json,
    )


def add_commands(sub: Any) -> None:
    """The `demo` command, added to the `grasp-hal` sub-parsers `sub`."""

    p = sub.add_parser("demo", help="lockstep sim stack, reset a trial, pick and place, shut down")
    add_driver_arguments(p)
    p.add_argument("--object", default="pipe")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--video", metavar="FILE.mp4", help="render the run offscreen into this file")
    p.add_argument("--clock", choices=["realtime", "lockstep"], default="lockstep")
    p.add_argument("--primitive", default="pick_and_place")
    p.add_argument("--params", metavar="JSON")
    p.add_argument("--timeout", type=float, default=300.0)
    p.add_argument("--json", action="store_true", help="print the whole reply as JSON, not the summary")
    add_latency_arguments(p)
    p.set_defaults(fn=cmd_demo)
