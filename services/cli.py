"""The service's commands of `grasp-hal`: launch the service and talk to it.

Exit codes: 0 success; 1 the primitive (or demo) ran and failed; 2 bad input,
an error reply, or the service is unreachable; 3 the driver could not be
configured (e.g. no CAN bus for ``--driver barrett``).
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

from grasp_hal.services.configs import (
    ConfigError,
    add_driver_arguments,
    add_latency_arguments,
    driver_config_of,
    load_json_arg,
)
from grasp_hal.services.keys import DEFAULT_ROBOT, KeyExprError
from grasp_hal.services.zenoh_config import DEFAULT_ENDPOINT, ZenohConfigError

EXIT_OK, EXIT_FAILED, EXIT_ERROR, EXIT_DRIVER = 0, 1, 2, 3


def _print(obj: Any) -> None:
    print(json.dumps(obj, indent=2, allow_nan=False, default=str))


def _client(args: argparse.Namespace) -> Any:
    from grasp_hal.services.client import Client

    return Client(
        connect=args.connect or [DEFAULT_ENDPOINT], robot=args.robot, config_file=args.config
    )


def _stop_on_signals() -> threading.Event:
    stop = threading.Event()

    def handler(signum: int, _frame: Any) -> None:
        stop.set()

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)
    return stop


# ------------------------------------------------------------------ commands


def cmd_launch(args: argparse.Namespace) -> int:
    from grasp_hal.services.supervisor import main
    from grasp_hal.services.supervisor_config import SupervisorConfig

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
        return main(config, _stop_on_signals())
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


def cmd_run(args: argparse.Namespace) -> int:
    from grasp_hal.services.client import ServiceError

    params = load_json_arg(args.params, "--params") if args.params else None
    request: dict[str, Any] = {}
    if args.perceived:
        request.update(load_json_arg(args.perceived, "--perceived"))
    with _client(args) as c:
        try:
            reply = c.run(args.primitive, params=params, timeout=args.timeout, **request)
        except ServiceError as exc:
            _print(exc.body)
            return EXIT_ERROR
    _print(reply)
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
    with _client(args) as c:
        _print(c.reset(object=obj, seed=args.seed, perception_error=pe, timeout=args.timeout))
    return EXIT_OK


def _object_from_file(path: str, name: str | None) -> dict[str, Any]:
    """The spec of one object of an object file ({"objects": [...]}, JSON or TOML);
    `name` picks one when the file holds several."""
    from grasp_hal.sim_driver.objects import load_object_file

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
        with _client(args) as c:
            _print(getattr(c, method)(**{k: getattr(args, v) for k, v in kwargs.items()}))
        return EXIT_OK

    return run


def cmd_series(args: argparse.Namespace) -> int:
    with _client(args) as c:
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
    stop = _stop_on_signals()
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

    with _client(args) as c:
        sub = c.subscribe(args.topic, on_sample)
        stop.wait(args.timeout if args.timeout else None)
        sub.undeclare()
    return EXIT_OK if not args.count or count[0] >= args.count else EXIT_ERROR


def cmd_model(args: argparse.Namespace) -> int:
    if args.urdf:
        from grasp_hal.robot_model.urdf import robot_urdf

        if args.scene or args.object:
            print("grasp-hal model: --urdf is the robot alone (no --scene, --object)", file=sys.stderr)
            return EXIT_ERROR
        xml = robot_urdf()
    elif args.scene:
        from grasp_hal.sim_driver.objects import get_object
        from grasp_hal.sim_driver.scene import scene_mjcf

        try:
            xml = scene_mjcf(get_object(args.object) if args.object else None)
        except ValueError as exc:
            print(f"grasp-hal model: {exc}", file=sys.stderr)
            return EXIT_ERROR
    else:
        from grasp_hal.robot_model.mjcf import robot_mjcf

        if args.object:
            print("grasp-hal model: --object needs --scene", file=sys.stderr)
            return EXIT_ERROR
        xml = robot_mjcf()
    Path(args.out).write_text(xml, encoding="utf-8")
    print(f"wrote {args.out}")
    return EXIT_OK


def cmd_bench(args: argparse.Namespace) -> int:
    from grasp_hal.services.bench import bench_lockstep, bench_loop

    if args.bench == "lockstep":
        result = bench_lockstep(args.object, args.seed, args.child_mode, args.nice, args.pingpong_seconds,
                                command_latency=args.command_latency, latency_jitter=args.latency_jitter,
                                controller_rate=args.controller_rate)
    else:
        result = bench_loop(args.rate, args.seconds, args.child_mode, args.nice,
                            command_latency=args.command_latency, latency_jitter=args.latency_jitter,
                            controller_rate=args.controller_rate)
    _print(result)
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2), encoding="utf-8")
    return EXIT_OK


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
        as_json=args.json,
    )


def cmd_secure_config(args: argparse.Namespace) -> int:
    from grasp_hal.services.secure import write_secure_deployment

    files = write_secure_deployment(args.out, tls=args.tls)
    _print({k: str(v) for k, v in files.items()})
    print(f"grasp-hal secure-config: launch with `grasp-hal launch --deploy {files['deploy']}`"
          f"{' --listen tls/127.0.0.1:7447' if args.tls else ''}; clients use --config "
          f"{files['operator']} (or observer.json5 to read only)", file=sys.stderr)
    return EXIT_OK


# -------------------------------------------------------------------- parser


def _net(p: argparse.ArgumentParser, timeout: float = 5.0) -> None:
    p.add_argument("--robot", default=DEFAULT_ROBOT, help="robot id (default %(default)s)")
    p.add_argument(
        "--connect",
        action="append",
        metavar="EP",
        help=f"router endpoint (default {DEFAULT_ENDPOINT}); repeatable",
    )
    p.add_argument("--config", metavar="FILE", help="JSON5 Zenoh config (TLS, auth)")
    p.add_argument("--timeout", type=float, default=timeout, metavar="S", help="reply timeout [s]")


def add_commands(sub: Any) -> None:
    """The service's commands, added to the `grasp-hal` sub-parsers `sub`."""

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

    p = sub.add_parser("run", help="run a primitive and print its reply")
    p.add_argument("primitive")
    p.add_argument("--params", metavar="JSON", help="primitive parameters, JSON or @FILE")
    p.add_argument("--perceived", metavar="JSON", help="a perceived scene overriding the topic's")
    _net(p, timeout=120.0)
    p.set_defaults(fn=cmd_run)

    p = sub.add_parser("reset", help="sim: reset a trial, print the true and perceived pose")
    p.add_argument("--object", help="library object name (or the one to take from --object-file)")
    p.add_argument(
        "--object-file", metavar="F", help='object file ({"objects": [...]}, JSON or TOML)'
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--perception-error", metavar="JSON", help="ranges of the perception error")
    _net(p, timeout=20.0)
    p.set_defaults(fn=cmd_reset)

    p = sub.add_parser("arm", help="re-arm the driver (IDLE/HOLD/FAULT -> ACTIVE)")
    p.add_argument("--release", action="store_true", help="also release a latched e-stop")
    _net(p)
    p.set_defaults(fn=_simple("arm", release="release"))

    p = sub.add_parser("hold", help="put the driver in HOLD")
    p.add_argument("--reason", default="cli")
    _net(p)
    p.set_defaults(fn=_simple("hold", reason="reason"))

    p = sub.add_parser("estop", help="latch the e-stop (or release it)")
    p.add_argument("--release", action="store_true")
    _net(p)
    p.set_defaults(fn=_simple("estop", release="release"))

    p = sub.add_parser("status", help="the supervisor's health report")
    _net(p)
    p.set_defaults(fn=_simple("health"))

    p = sub.add_parser("driver-status", help="the driver's counters and timings")
    _net(p)
    p.set_defaults(fn=_simple("driver_status"))

    p = sub.add_parser("cancel", help="cancel the running primitive")
    _net(p)
    p.set_defaults(fn=_simple("cancel"))

    p = sub.add_parser("series", help="time series of a finished goal")
    p.add_argument("goal_id")
    p.add_argument("--out", metavar="FILE")
    _net(p, timeout=10.0)
    p.set_defaults(fn=cmd_series)

    p = sub.add_parser("echo", help="print a topic as JSON lines")
    p.add_argument("topic", choices=["state", "command", "perception", "events", "estop"])
    p.add_argument("--count", type=int, default=0, help="stop after N messages")
    _net(p, timeout=0.0)
    p.set_defaults(fn=cmd_echo)

    p = sub.add_parser("model", help="write the MJCF of the robot (or of the scene), or its URDF")
    p.add_argument("--out", required=True, metavar="FILE")
    p.add_argument("--urdf", action="store_true", help="a URDF of the arm and hand (the MJCF's kinematics)")
    p.add_argument("--scene", action="store_true", help="the whole scene (table, object)")
    p.add_argument("--object", help="object of the scene")
    p.set_defaults(fn=cmd_model)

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

    p = sub.add_parser("secure-config", help="write a user/password + ACL (+ TLS) deployment")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--tls", action="store_true", help="also make a CA and a router certificate (openssl)")
    p.set_defaults(fn=cmd_secure_config)



def run(args: argparse.Namespace) -> int:
    """Run the command parsed into `args` (its `fn`), with the CLI's logging and exit codes."""
    level = args.log.upper()
    if args.command == "launch" and args.log == "WARNING":
        level = "INFO"
    logging.basicConfig(
        level=level, stream=sys.stderr, format="%(asctime)s %(name)s %(levelname)s %(message)s"
    )
    args.log = level
    from grasp_hal.services.client import ServiceError

    try:
        return int(args.fn(args))
    except ServiceError as exc:
        _print(exc.body)
        print(f"grasp-hal {args.command}: {exc}", file=sys.stderr)
        return EXIT_ERROR
    except (ConfigError, ZenohConfigError, KeyExprError, ValueError) as exc:
        print(f"grasp-hal {args.command}: {exc}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        return EXIT_FAILED
    except BrokenPipeError:  # output piped into `head`
        sys.stderr.close()
        return EXIT_OK

