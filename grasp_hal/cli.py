"""`grasp-hal`: the service's commands, the object generator's and the evaluation's, in one parser.

Exit codes: 0 success; 1 the primitive (or demo) ran and failed; 2 bad input,
an error reply, or the service is unreachable; 3 the driver could not be
configured (e.g. no CAN bus for ``--driver barrett``).
"""

from __future__ import annotations

import argparse

from grasp_hal.evaluation import cli as evaluation_cli
from grasp_hal.services import cli as services_cli
from grasp_hal.sim_driver.objects_cli import add_objects_command


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="grasp-hal", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--log", default=None, help="log level (default WARNING; launch: INFO)")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")
    services_cli.add_commands(sub)
    add_objects_command(sub)
    evaluation_cli.add_commands(sub)
    return ap


def main(argv: list[str] | None = None) -> int:
    return services_cli.run(parser().parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
