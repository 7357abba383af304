"""The commands that talk to a running service: run a primitive, reset a trial, arm, hold, e-stop,
status, cancel, a goal's series, and echo a topic."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from grasp_hal.services.commands.support import (
    EXIT_ERROR,
    EXIT_FAILED,
    EXIT_OK,
    add_network_arguments,
    client_of,
    print_json,
    stop_on_signals,
)
from grasp_hal.services.configs import load_json_arg


def cmd_run(args: argparse.Namespace) -> int:
    from grasp_hal.services.client import ServiceError

    params = load_json_arg(args.params, "--params") if args.params else None
    request: dict[str, Any] = {}
    if args.perceived:
        request.update(load_json_arg(args.perceived, "--perceived"))
    with client_of(args) as c:
        try:
            reply = c.run(args.primitive, params=params, timeout=args.timeout, **request)
        except ServiceError as exc:
            print_json(exc.body)
            return EXIT_ERROR
    print_json(reply)
    return EXIT_OK if reply.get("success") else EXIT_FAILED


def cmd_reset(args: argparse.Namespace) -> int:
    obj: Any = args.object
    if args.object_file:
        obj = _object_from_file(args.object_file, args.object)
    pe = (
        load_json_arg(args.perception_error, "--perception-error")
        if args.perception_error
        else None
    )
    with client_of(args) as c:
        print_json(c.reset(object=obj, seed=args.seed, perception_error=pe, timeout=args.timeout))
    return EXIT_OK


def _object_from_file(path: str, name: str | None) -> dict[str, Any]:
    """The spec of one object of an object file ({"objects": [...]}, JSON or TOML);
    `name` picks one when the file holds several."""
    from grasp_hal.sim_driver.object_files import load_object_file

    try:
        specs = load_object_file(path)
    except OSError as exc:
        raise ValueError(f"--object-file: {exc}") from None
    if name is not None:
        specs = [s for s in specs if s.name == name]
        if not specs:
            raise ValueError(f"--object-file {path}: no object named {name!r}")
    elif len(specs) > 1:
        names = ", ".join(s.name for s in specs)
        raise ValueError(f"--object-file {path}: holds {names}; pick one with --object NAME")
    return specs[0].to_dict()


def _simple(method: str, **kwargs: Any) -> Any:
    def run(args: argparse.Namespace) -> int:
        with client_of(args) as c:
            print_json(getattr(c, method)(**{k: getattr(args, v) for k, v in kwargs.items()}))
        return EXIT_OK

    return run


def cmd_series(args: argparse.Namespace) -> int:
    with client_of(args) as c:
        reply = c.series(args.goal_id)
    text = json.dumps(reply, allow_nan=False)
    if args.out:
        Path(args.out).write_text(text, encoding="utf-8")
        print(f"wrote {args.out}")
    else:
        print(text)
    return EXIT_OK


def cmd_echo(args: argparse.Namespace) -> int:
    import msgpack

    from grasp_hal.hal.errors import MessageError
    from grasp_hal.hal.messages import decode_command, decode_state

    checks = {"state": decode_state, "command": decode_command}
    stop = stop_on_signals()
    count = [0]

    def on_sample(sample: Any) -> None:
        raw = sample.payload.to_bytes()
        try:
            if args.topic in checks:
                checks[args.topic](raw)
            body = (
                msgpack.unpackb(raw, raw=False)
                if args.topic != "estop"
                else {"estop": raw.decode("utf-8", "replace")}
            )
        except (MessageError, ValueError) as exc:
            body = {"error": str(exc)}
        if stop.is_set():
            return
        print(json.dumps(body, default=str), flush=True)
        count[0] += 1
        if args.count and count[0] >= args.count:
            stop.set()

    with client_of(args) as c:
        sub = c.subscribe(args.topic, on_sample)
        stop.wait(args.timeout if args.timeout else None)
        sub.undeclare()
    return EXIT_OK if not args.count or count[0] >= args.count else EXIT_ERROR


def add_commands(sub: Any) -> None:
    """The commands to a running service, added to the `grasp-hal` sub-parsers `sub`."""

    p = sub.add_parser("run", help="run a primitive and print its reply")
    p.add_argument("primitive")
    p.add_argument("--params", metavar="JSON", help="primitive parameters, JSON or @FILE")
    p.add_argument("--perceived", metavar="JSON", help="a perceived scene overriding the topic's")
    add_network_arguments(p, timeout=120.0)
    p.set_defaults(fn=cmd_run)

    p = sub.add_parser("reset", help="sim: reset a trial, print the true and perceived pose")
    p.add_argument("--object", help="library object name (or the one to take from --object-file)")
    p.add_argument(
        "--object-file", metavar="F", help='object file ({"objects": [...]}, JSON or TOML)'
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--perception-error", metavar="JSON", help="ranges of the perception error")
    add_network_arguments(p, timeout=20.0)
    p.set_defaults(fn=cmd_reset)

    p = sub.add_parser("arm", help="re-arm the driver (IDLE/HOLD/FAULT -> ACTIVE)")
    p.add_argument("--release", action="store_true", help="also release a latched e-stop")
    add_network_arguments(p)
    p.set_defaults(fn=_simple("arm", release="release"))

    p = sub.add_parser("hold", help="put the driver in HOLD")
    p.add_argument("--reason", default="cli")
    add_network_arguments(p)
    p.set_defaults(fn=_simple("hold", reason="reason"))

    p = sub.add_parser("estop", help="latch the e-stop (or release it)")
    p.add_argument("--release", action="store_true")
    add_network_arguments(p)
    p.set_defaults(fn=_simple("estop", release="release"))

    p = sub.add_parser("status", help="the supervisor's health report")
    add_network_arguments(p)
    p.set_defaults(fn=_simple("health"))

    p = sub.add_parser("driver-status", help="the driver's counters and timings")
    add_network_arguments(p)
    p.set_defaults(fn=_simple("driver_status"))

    p = sub.add_parser("cancel", help="cancel the running primitive")
    add_network_arguments(p)
    p.set_defaults(fn=_simple("cancel"))

    p = sub.add_parser("series", help="time series of a finished goal")
    p.add_argument("goal_id")
    p.add_argument("--out", metavar="FILE")
    add_network_arguments(p, timeout=10.0)
    p.set_defaults(fn=cmd_series)

    p = sub.add_parser("echo", help="print a topic as JSON lines")
    p.add_argument("topic", choices=["state", "command", "perception", "events", "estop"])
    p.add_argument("--count", type=int, default=0, help="stop after N messages")
    add_network_arguments(p, timeout=0.0)
    p.set_defaults(fn=cmd_echo)
