"""The service's commands of `grasp-hal`: launch the service and talk to it.

Exit codes: 0 success; 1 the primitive (or demo) ran and failed; 2 bad input,
an error reply, or the service is unreachable; 3 the driver could not be
configured (e.g. no CAN bus for ``--driver barrett``).
"""

from __future__ import annotations

import argparse
import logging
import sys
from typing import Any

from grasp_hal.services.commands import bench, client_requests, demo, launch, model, secure_config
from grasp_hal.services.commands.support import EXIT_ERROR, EXIT_FAILED, EXIT_OK, print_json
from grasp_hal.services.configs import ConfigError
from grasp_hal.services.keys import KeyExprError
from grasp_hal.services.zenoh_config import ZenohConfigError


def add_commands(sub: Any) -> None:
    """The service's commands, added to the `grasp-hal` sub-parsers `sub`."""
    for group in (launch, client_requests, model, bench, demo, secure_config):  # the order of `--help`
        group.add_commands(sub)


def run(args: argparse.Namespace) -> int:
    """Run the command parsed into `args` (its `fn`), with the CLI's logging and exit codes."""
    args.log_given = args.log is not None
    level = (args.log or "WARNING").upper()
    if args.command == "launch" and args.log is None:
        level = "INFO"
    logging.basicConfig(
        level=level, stream=sys.stderr, format="%(asctime)s %(name)s %(levelname)s %(message)s"
    )
    args.log = level
    from grasp_hal.services.client import ServiceError

    try:
        return int(args.fn(args))
    except ServiceError as exc:
        print_json(exc.body)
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

