"""What the commands share: exit codes, JSON output, the network flags and the client they make,
and a stop on SIGINT/SIGTERM."""

from __future__ import annotations

import argparse
import json
import signal
import threading
from typing import Any

from grasp_hal.services.keys import DEFAULT_ROBOT
from grasp_hal.services.zenoh_config import DEFAULT_ENDPOINT

EXIT_OK, EXIT_FAILED, EXIT_ERROR, EXIT_DRIVER = 0, 1, 2, 3


def print_json(obj: Any) -> None:
    print(json.dumps(obj, indent=2, allow_nan=False, default=str))


def client_of(args: argparse.Namespace) -> Any:
    from grasp_hal.services.client import Client

    return Client(
        connect=args.connect or [DEFAULT_ENDPOINT], robot=args.robot, config_file=args.config
    )


def stop_on_signals() -> threading.Event:
    stop = threading.Event()

    def handler(signum: int, _frame: Any) -> None:
        stop.set()

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)
    return stop


def add_network_arguments(p: argparse.ArgumentParser, timeout: float = 5.0) -> None:
    p.add_argument("--robot", default=DEFAULT_ROBOT, help="robot id (default %(default)s)")
    p.add_argument(
        "--connect",
        action="append",
        metavar="EP",
        help=f"router endpoint (default {DEFAULT_ENDPOINT}); repeatable",
    )
    p.add_argument("--config", metavar="FILE", help="JSON5 Zenoh config (TLS, auth)")
    p.add_argument("--timeout", type=float, default=timeout, metavar="S", help="reply timeout [s]")
