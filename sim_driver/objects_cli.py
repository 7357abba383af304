"""`grasp-hal objects generate`: random objects (sim_driver.object_families) into an object file.

    grasp-hal objects generate --count 20 --seed 3 --out objs.json [--families tool,box]
    grasp-hal eval --object-file objs.json --trials 5
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

EXIT_OK, EXIT_ERROR = 0, 2


def add_objects_command(sub: Any) -> None:
    """Add ``objects`` (with ``generate``) to the subparsers ``sub`` of the grasp-hal parser."""
    from grasp_hal.sim_driver.object_families import FAMILIES, MAX_COUNT, MAX_SEED

    p = sub.add_parser("objects", help="object files: generate random graspable objects")
    osub = p.add_subparsers(dest="objects_command", required=True, metavar="ACTION")
    g = osub.add_parser("generate", help="random objects from the documented families into an object file",
                        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    g.add_argument("--count", type=int, required=True, help=f"objects to draw, 1..{MAX_COUNT}")
    g.add_argument("--seed", type=int, required=True, help=f"0..{MAX_SEED}; object i depends on (seed, i) only")
    g.add_argument("--out", required=True, metavar="FILE.json", help="the object file to write")
    g.add_argument("--families", metavar="A,B",
                   help=f"families taking turns (default all: {','.join(FAMILIES)})")
    g.set_defaults(fn=cmd_objects_generate)


def cmd_objects_generate(args: argparse.Namespace) -> int:
    """Draw and write the objects; a bad argument is refused naming the option and its range."""
    from grasp_hal.sim_driver.object_families import generate, write_object_file

    families = args.families.split(",") if args.families is not None else None
    try:
        objects = generate(args.count, args.seed, families)
        path = write_object_file(objects, args.out)
    except ValueError as exc:  # "count must be ..." -> "--count must be ..."
        print(f"grasp-hal objects generate: --{exc}", file=sys.stderr)
        return EXIT_ERROR
    except OSError as exc:
        print(f"grasp-hal objects generate: --out: {exc}", file=sys.stderr)
        return EXIT_ERROR
    counts: dict[str, int] = {}
    for o in objects:
        counts[o.family] = counts.get(o.family, 0) + 1
    tilted = sum(1 for o in objects if o.tilt_deg)
    summary = ", ".join(f"{k} {v}" for k, v in counts.items())
    print(f"wrote {len(objects)} objects to {path} ({summary}; {tilted} with a tilted rest)")
    return EXIT_OK
