"""Build the frozen config dataclasses of the processes from plain maps (JSON).

The supervisor hands each child its config as one JSON argument; an error
names the field, the value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
from typing import Any, TypeVar

import numpy as np

T = TypeVar("T")


class ConfigError(ValueError):
    """A process config is wrong; the message names the field."""


def from_dict(cls: type[T], data: dict[str, Any], where: str = "") -> T:
    """`cls(**data)`, a nested map built into the field's dataclass (the type of its
    default) and a list into a tuple where the default is one.

    An error names the dotted field (`where` its section): ``driver.core.watchdog:
    expected seconds in [0.002, 1], got 5``.
    """
    if not isinstance(data, dict):
        raise ConfigError(f"{where or 'config'}: expected a map, got {type(data).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(f"{where or 'config'}: unknown field(s) {unknown}; allowed: {sorted(fields)}")
    kwargs: dict[str, Any] = {}
    for k, v in data.items():
        default = _default(fields[k])
        if dataclasses.is_dataclass(default) and isinstance(v, dict):
            # a field its class requires (no default) is the default instance's unless given
            required = {f.name: getattr(default, f.name) for f in dataclasses.fields(default)
                        if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING}
            v = from_dict(type(default), {**_plain(required), **v}, f"{where}.{k}" if where else k)
        elif isinstance(default, tuple) and isinstance(v, list):
            v = tuple(v)
        kwargs[k] = v
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as exc:
        msg = str(exc)
        if not where:
            raise ConfigError(msg) from None
        head = msg.split(":", 1)[0].split(".", 1)[0].split("[", 1)[0]
        raise ConfigError(f"{where}.{msg}" if head in fields else f"{where}: {msg}") from None


def _plain(values: dict[str, Any]) -> dict[str, Any]:
    return {k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in values.items()}


def _default(f: dataclasses.Field[Any]) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return None


def to_dict(config: Any) -> dict[str, Any]:
    """The JSON-able map of a config dataclass (inverse of `from_dict`)."""
    out = {}
    for f in dataclasses.fields(config):
        v = getattr(config, f.name)
        if dataclasses.is_dataclass(v):
            v = to_dict(v)
        elif isinstance(v, np.ndarray):
            v = v.tolist()
        out[f.name] = v
    return out


def to_json(config: Any) -> str:
    return json.dumps(to_dict(config))


def load_json_arg(text: str, where: str) -> dict[str, Any]:
    """A JSON map from a command-line argument: inline JSON, or ``@FILE``."""
    try:
        if text.startswith("@"):
            with open(text[1:], encoding="utf-8") as fh:
                text = fh.read()
        obj = json.loads(text)
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{where}: not valid JSON ({exc})") from None
    if not isinstance(obj, dict):
        raise ConfigError(f"{where}: expected a JSON object")
    return obj


def renice(increment: int) -> None:
    """Change this process's scheduling priority (a real-time loop wants a negative one)."""
    if increment:
        try:
            os.nice(increment)
        except OSError as exc:
            logging.getLogger(__name__).warning(
                "nice %+d refused (%s): running at the default priority", increment, exc
            )


def node_entry(argv: list[str] | None, prog: str, doc: str | None, cls: type[T], what: str,
               main: Any, exit_config: int = 2) -> int:
    """The thin command-line entry every process shares: `--json CONFIG` (or
    @FILE) and `--log LEVEL`, the config checked, SIGTERM/SIGINT -> a clean stop."""
    import argparse
    import signal
    import sys
    import threading

    ap = argparse.ArgumentParser(prog=prog, description=doc,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", default="{}", help=f"{cls.__name__} as JSON, or @FILE")
    ap.add_argument("--log", default="INFO")
    args = ap.parse_args(argv)
    logging.basicConfig(level=args.log.upper(), stream=sys.stderr,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    try:
        config = from_dict(cls, load_json_arg(args.json, "--json"), what)
    except ConfigError as exc:
        print(f"grasp-hal {what}: {exc}", file=sys.stderr)
        return exit_config
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    return int(main(config, stop))


def add_latency_arguments(p: Any) -> None:
    """The driver loop's timing flags (a stack's ``driver.core``): ``--command-latency S`` and
    ``--latency-jitter P`` (the simulated command latency, `runtime.latency`), ``--controller-rate
    HZ`` and ``--watchdog S``."""
    p.add_argument("--watchdog", type=float, default=None, metavar="S",
                   help="command watchdog [s] (default 0.01 at the controller's default rate, plus the "
                        "controller's extra periods when it runs slower)")
    p.add_argument("--controller-rate", type=float, default=None, metavar="HZ",
                   help="the controller's rate: the driver's 500 Hz divided by a whole number "
                        "(default: 500); slower, the driver's joint servo carries the arm between commands")
    p.add_argument("--command-latency", type=float, default=None, metavar="S",
                   help="sim: the command answering the state of time t acts from t + S on, in whole "
                        "periods (default: one period, 0.002 s, as measured on the realtime clock; "
                        "0 reproduces a loop without latency, for comparison only)")
    p.add_argument("--latency-jitter", type=float, default=0.0, metavar="P",
                   help="sim: probability that a command acts one period later still, drawn from the "
                        "trial's seed (default 0)")


#: The timing flags' fields of ``driver.core`` (`add_latency_arguments`).
TIMING_FLAGS = ("watchdog", "controller_rate", "command_latency", "latency_jitter")


def timing_of(args: Any) -> dict[str, Any]:
    """The ``driver.core`` fields the timing flags of `args` set (those given)."""
    return {k: getattr(args, k) for k in TIMING_FLAGS if getattr(args, k, None) is not None}


def latency_flags(args: Any) -> list[str]:
    """The timing flags of `args` (`add_latency_arguments`) as `grasp-hal launch` arguments (for child stacks)."""
    out: list[str] = []
    if getattr(args, "command_latency", None) is not None:
        out += ["--command-latency", repr(float(args.command_latency))]
    if getattr(args, "latency_jitter", 0.0):
        out += ["--latency-jitter", repr(float(args.latency_jitter))]
    if getattr(args, "controller_rate", None) is not None:
        out += ["--controller-rate", repr(float(args.controller_rate))]
    if getattr(args, "watchdog", None) is not None:
        out += ["--watchdog", repr(float(args.watchdog))]
    return out


#: ``--bus`` of the Barrett driver: its CAN adapter, or the WAM emulated at the CAN level.
BUSES = ("adapter", "emulator")


def add_driver_arguments(p: Any, object_help: str | None = None) -> None:
    """``--driver NAME`` and ``--bus adapter|emulator`` (the Barrett driver's bus)."""
    p.add_argument("--driver", default="sim", help="HAL driver: sim or barrett (default sim)")
    p.add_argument("--bus", choices=BUSES, default=None,
                   help="barrett: 'adapter' (the arm's CAN adapter, driver config can_backend and "
                        "can_interface; the default) or 'emulator' (the WAM emulated at the CAN level, "
                        "MuJoCo behind it and a person at the pendant who activates it; it runs trials)")


def driver_config_of(driver: str, bus: str | None, config: dict[str, Any] | None = None,
                     object_name: str | None = None) -> dict[str, Any]:
    """The driver's keyword config from the command line: `config` (``--driver-config``)
    with ``--bus`` and ``--object`` put where the driver takes them.

    Raises:
        ConfigError: ``--bus`` without the Barrett driver, ``--object`` without a
            simulated scene, or a ``--bus`` the driver config contradicts.
    """
    out = dict(config or {})
    if bus is not None and driver != "barrett":
        raise ConfigError(f"--bus {bus}: only the barrett driver has a bus (this is --driver {driver})")
    if bus == "emulator":
        if out.get("can_bus", "emulator") != "emulator":
            raise ConfigError(f"--bus emulator: the driver config says can_bus={out['can_bus']!r}")
        options = out.get("can_bus_options") or {}
        if not isinstance(options, dict):
            raise ConfigError("--driver-config: can_bus_options: expected a map of the emulator's options")
        options = {"attendant": True, **options}
        if object_name:
            sim = options.get("sim") or {}
            if not isinstance(sim, dict):
                raise ConfigError("--driver-config: can_bus_options.sim: expected a map of the sim's options")
            options["sim"] = {**sim, "object": object_name}
        out.update(can_bus="emulator", can_bus_options=options)
    elif object_name:
        if driver != "sim":
            raise ConfigError("--object: for a simulated scene only (--driver sim, or --driver barrett "
                              "--bus emulator)")
        out["object"] = object_name
    if bus == "adapter" and out.get("can_bus", "adapter") != "adapter":
        raise ConfigError(f"--bus adapter: the driver config says can_bus={out['can_bus']!r}")
    return out


def driver_flags(args: Any) -> list[str]:
    """The driver flags of `args` as `grasp-hal launch` arguments (for child stacks)."""
    out = ["--driver", getattr(args, "driver", "sim") or "sim"]
    if getattr(args, "bus", None):
        out += ["--bus", args.bus]
    return out
