"""`grasp-hal model`: the MJCF of the robot or of the scene, or the robot's URDF, written to a file."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from grasp_hal.services.commands.support import EXIT_ERROR, EXIT_OK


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


def add_commands(sub: Any) -> None:
    """The `model` command, added to the `grasp-hal` sub-parsers `sub`."""

    p = sub.add_parser("model", help="write the MJCF of the robot (or of the scene), or its URDF")
    p.add_argument("--out", required=True, metavar="FILE")
    p.add_argument("--urdf", action="store_true", help="a URDF of the arm and hand (the MJCF's kinematics)")
    p.add_argument("--scene", action="store_true", help="the whole scene (table, object)")
    p.add_argument("--object", help="object of the scene")
    p.set_defaults(fn=cmd_model)
