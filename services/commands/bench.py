"""`grasp-hal bench`: the closed loop across processes measured (`services.bench`)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from grasp_hal.services.commands.support import EXIT_OK, print_json
from grasp_hal.services.configs import add_latency_arguments


def cmd_bench(args: argparse.Namespace) -> int:
    from grasp_hal.services.bench import bench_lockstep, bench_loop

    if args.bench == "lockstep":
        result = bench_lockstep(args.object, args.seed, args.child_mode, args.nice, args.pingpong_seconds,
                                command_latency=args.command_latency, latency_jitter=args.latency_jitter,
                                controller_rate=args.controller_rate, watchdog=args.watchdog)
    else:
        result = bench_loop(args.rate, args.seconds, args.child_mode, args.nice,
                            command_latency=args.command_latency, latency_jitter=args.latency_jitter,
                            controller_rate=args.controller_rate, watchdog=args.watchdog)
    print_json(result)
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2), encoding="utf-8")
    return EXIT_OK


def add_commands(sub: Any) -> None:
    """The `bench` command and its two benchmarks, added to the `grasp-hal` sub-parsers `sub`."""

    p = sub.add_parser("bench", help="measure the closed loop across processes")
    bsub = p.add_subparsers(dest="bench", required=True)
    b = bsub.add_parser(
        "loop", help="driver state -> controller -> command, and a Zenoh ping-pong floor"
    )
    b.add_argument("--rate", type=float, default=500.0, metavar="HZ")
    b.add_argument("--seconds", type=float, default=10.0, metavar="S")
    b.add_argument("--json", metavar="OUT", help="also write the result here")
    b.add_argument("--child-mode", choices=["peer", "client"], default="peer")
    b.add_argument("--nice", type=int, default=0, help="priority change of the processes")
    add_latency_arguments(b)
    b.set_defaults(fn=cmd_bench)
    b = bsub.add_parser(
        "lockstep",
        help="a lockstep pick-and-place through the processes, beside the same trial in one "
        "process and a back-to-back Zenoh ping-pong",
    )
    b.add_argument("--object", default="hammer")
    b.add_argument("--seed", type=int, default=1)
    b.add_argument("--pingpong-seconds", type=float, default=10.0, metavar="S")
    b.add_argument("--json", metavar="OUT", help="also write the result here")
    b.add_argument("--child-mode", choices=["peer", "client"], default="peer")
    b.add_argument("--nice", type=int, default=0, help="priority change of the processes")
    add_latency_arguments(b)
    b.set_defaults(fn=cmd_bench)
