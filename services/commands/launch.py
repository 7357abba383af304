"""`grasp-hal launch`: the supervisor, driver and controller (and a recorder) until SIGINT/SIGTERM."""

from __future__ import annotations

import argparse
import dataclasses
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
    from_dict,
    load_json_arg,
    timing_of,
)
from grasp_hal.services.driver_config import DriverSettings
from grasp_hal.services.supervisor_config import SupervisorConfig
from grasp_hal.services.zenoh_config import DEFAULT_ENDPOINT


def cmd_launch(args: argparse.Namespace) -> int:
    from grasp_hal.services.supervisor import main

    try:
        config = stack_config(args)
    except (ConfigError, ValueError) as exc:
        print(f"grasp-hal launch: {exc}", file=sys.stderr)
        return EXIT_ERROR
    recorder = None
    if config.recorder.path:
        from grasp_hal.services.zenoh_config import local_endpoints

        argv = [sys.executable, "-m", "grasp_hal.services.recorder", "--robot", config.robot,
                "--out", config.recorder.path, "--connect", local_endpoints(config.listen[:1])[0]]
        if args.deploy and "recorder" in (dep := load_deployment(args.deploy)):
            argv += ["--config", dep["recorder"]]
        recorder = subprocess.Popen(argv, start_new_session=True)
    try:
        return main(config, stop_on_signals())
    finally:
        if recorder is not None:
            recorder.send_signal(signal.SIGTERM)
            try:
                recorder.wait(timeout=10)
            except subprocess.TimeoutExpired:
                recorder.kill()


def stack_config(args: argparse.Namespace) -> SupervisorConfig:
    """The stack's config: ``--stack-config FILE`` (JSON or TOML), the flags given over it.

    Raises:
        ConfigError: a field the file or a flag gets wrong, named by its dotted path.
    """
    data = load_stack_file(args.stack_config) if args.stack_config else {}
    driver = _section(data, "driver")
    core = _section(driver, "core")
    flags: dict[str, Any] = {
        "robot": args.robot, "listen": args.listen, "connect": args.connect, "zenoh_config_file": args.config,
        "child_mode": args.child_mode, "nice": args.nice,
        "log_level": args.log if getattr(args, "log_given", True) else None,
    }
    if args.deploy:
        dep = load_deployment(args.deploy)
        flags["zenoh_config_file"] = dep.get("router", args.config or data.get("zenoh_config_file"))
        flags["child_config_files"] = {k: dep[k] for k in ("driver", "controller") if k in dep}
        flags["child_mode"] = dep.get("child_mode", "client")
    data.update({k: (tuple(v) if isinstance(v, list) else v) for k, v in flags.items() if v is not None})
    if "log_level" not in data:
        data["log_level"] = args.log
    core.update({"clock": args.clock} if args.clock else {}, **timing_of(args))
    if args.driver:
        driver["name"] = args.driver
    given = load_json_arg(args.driver_config, "--driver-config") if args.driver_config else {}
    if given or args.bus or args.object:
        base = driver.get("config", {})
        if not isinstance(base, dict):
            raise ConfigError("driver.config: expected a map of the driver's keyword arguments")
        name = driver.get("name", _default_of(DriverSettings, "name"))
        driver["config"] = driver_config_of(name, args.bus, {**base, **given}, args.object)
    if args.primitives:
        _section(data, "controller")["primitives"] = args.primitives
    if args.record:
        _section(data, "recorder")["path"] = args.record
    return from_dict(SupervisorConfig, data)


def _section(data: dict[str, Any], name: str) -> dict[str, Any]:
    """The map `name` of `data` (made empty if absent); a wrong one is left for `from_dict` to name."""
    got = data.setdefault(name, {})
    return got if isinstance(got, dict) else {}


def _default_of(cls: type, name: str) -> Any:
    return next(f.default for f in dataclasses.fields(cls) if f.name == name)


def load_stack_file(path: str) -> dict[str, Any]:
    """A stack's config file: JSON, or TOML (``.toml``) with Python 3.11's tomllib."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"--stack-config {path}: {exc}") from None
    if path.endswith(".toml"):
        try:
            import tomllib
        except ImportError:  # Python < 3.11
            raise ConfigError(f"--stack-config {path}: TOML needs Python 3.11 (tomllib); "
                              "write the file as JSON") from None
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"--stack-config {path}: not valid TOML ({exc})") from None
    else:
        try:
            data = json.loads(text)
        except ValueError as exc:
            raise ConfigError(f"--stack-config {path}: not valid JSON ({exc})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"--stack-config {path}: expected a JSON object (a TOML table)")
    return data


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
        "launch", help="run the supervisor, driver and controller until SIGINT/SIGTERM",
        description="Run the supervisor, driver and controller until SIGINT/SIGTERM. The stack's settings "
                    "come from --stack-config FILE (services/README.md) and its defaults; a flag given "
                    "overrides the file.",
    )
    p.add_argument("--stack-config", metavar="FILE",
                   help="the stack's config, JSON (or TOML, FILE.toml): robot, network, driver (name, config, "
                        "core, limits), controller, recorder")
    add_driver_arguments(p)
    p.add_argument("--driver-config", metavar="JSON", help="driver keyword config, JSON or @FILE "
                                                           "(over the file's driver.config)")
    p.add_argument("--robot", help="robot id (default wam0)")
    p.add_argument("--clock", choices=["realtime", "lockstep"], help="the driver's clock (default realtime)")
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
    add_latency_arguments(p)
    p.add_argument(
        "--child-mode",
        choices=["peer", "client"],
        help="Zenoh mode of driver and controller (default peer)",
    )
    p.add_argument(
        "--primitives", metavar="MODULE:ATTR", help="primitive registry of the controller"
    )
    p.add_argument(
        "--nice", type=int, help="priority change of the children (root: -10)"
    )
    # unset unless given, so the file's values (else the config's defaults) stand
    p.set_defaults(fn=cmd_launch, driver=None, latency_jitter=None)
