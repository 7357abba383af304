"""`grasp-hal secure-config`: a user/password + ACL (+ TLS) deployment written to a folder."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from grasp_hal.services.commands.support import EXIT_OK, print_json


def cmd_secure_config(args: argparse.Namespace) -> int:
    from grasp_hal.services.secure import write_secure_deployment

    files = write_secure_deployment(args.out, tls=args.tls)
    print_json({k: str(v) for k, v in files.items()})
    print(f"grasp-hal secure-config: launch with `grasp-hal launch --deploy {files['deploy']}`"
          f"{' --listen tls/127.0.0.1:7447' if args.tls else ''}; clients use --config "
          f"{files['operator']} (or observer.json5 to read only)", file=sys.stderr)
    return EXIT_OK


def add_commands(sub: Any) -> None:
    """The `secure-config` command, added to the `grasp-hal` sub-parsers `sub`."""

    p = sub.add_parser("secure-config", help="write a user/password + ACL (+ TLS) deployment")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--tls", action="store_true", help="also make a CA and a router certificate (openssl)")
    p.set_defaults(fn=cmd_secure_config)
