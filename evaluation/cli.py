"""`grasp-hal eval` (randomized repeatability trials through the running service)
and `grasp-hal replay` (a recording printed or plotted)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import signal
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from grasp_hal.evaluation import resume
from grasp_hal.evaluation.report import build_report, commit, markdown
from grasp_hal.evaluation.runner import PAPER_ERROR, Progress, discover, plan, run_all
from grasp_hal.evaluation.trials import split_of
from grasp_hal.hal.driver import CONTROL_PERIOD
from grasp_hal.runtime.latency import DEFAULT_COMMAND_LATENCY
from grasp_hal.services.configs import (
    ConfigError,
    add_driver_arguments,
    add_latency_arguments,
    driver_config_of,
    driver_flags,
    latency_flags,
)

LIBRARY_DEFAULT = ["maglite", "screwdriver", "hammer"]  # the paper's Table 1


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--object", action="append", help="library object (repeatable); default: Table 1's three")
    p.add_argument("--object-file", help="TOML/JSON object specs to evaluate")
    p.add_argument("--trials", type=int, default=10, help="trials per object")
    p.add_argument("--seed", type=int, default=0,
                   help="run seed: below 1000 development (the defaults were tuned on 0), 1000 and up "
                        "test seeds no parameter was tuned on; recorded as config.split")
    p.add_argument("--perception-error", default=None,
                   help='JSON, default the paper\'s {"position_m": [0.01, 0.02], "orientation_deg": [5, 10]}')
    p.add_argument("--surface-error", type=float, default=None, metavar="M",
                   help="support-surface height error magnitude [m] (uniform in [0, this], random sign); "
                        "default 0.005 (0 with --perceive exact)")
    p.add_argument("--shape-error", type=float, default=None, metavar="M",
                   help="each perceived part's sizes and position coordinates off by up to this [m] (uniform, "
                        "either sign; at most 0.02); default 0.002 (0, and no other, with --perceive exact)")
    p.add_argument("--mass-unknown", action="store_true",
                   help="the perceived parts carry no mass (default: their masses, as an object catalogue "
                        "gives them): the wrist weighs the payload once lifted, and the centre of mass is "
                        "taken at the centre of the parts' volume")
    p.add_argument("--perceive", choices=("parts", "box", "exact"), default="parts",
                   help="the perceived object model: parts (each part's shape with the shape error), box (only "
                        "the oriented bounding box), exact (the simulator's own model with masses and a "
                        "horizontal position error: the runs before the imperfect model)")
    p.add_argument("--surface-tilt-error", type=float, default=0.0, metavar="DEG",
                   help="support-surface tilt error [deg]: the perceived normal (already off by the orientation "
                        "error) turned by up to this more (uniform in [0, this], about a random axis across it; "
                        "at most 20)")
    p.add_argument("--params", metavar="JSON",
                   help="pick_and_place parameters for every trial (JSON or @FILE), e.g. "
                        "'{\"release\": {\"finger_speed\": 0.4}}': an ablation on the same seeds")
    p.add_argument("--baseline", action="store_true", help="also run the geometric baseline on the same seeds")
    add_latency_arguments(p)
    add_driver_arguments(p)
    p.add_argument("--workers", type=int, default=1, help="simulated robots to start (wam0..wamK-1)")
    p.add_argument("--verbose", action="store_true",
                   help="the robots' log lines on the terminal (default: a file beside the report)")
    p.add_argument("--in-process", action="store_true",
                   help="run the trials in --workers processes on the in-process loopback (the service's "
                        "trial to the last digit, without the transport): for sweeps and ablations")
    p.add_argument("--connect", help="use robots already running behind this endpoint instead of starting them")
    p.add_argument("--json", help="write the report here")
    p.add_argument("--plots", help="write PNG plots into this folder")
    p.add_argument("--timeout", type=float, default=240.0, help="per-trial timeout [s]")
    p.add_argument("--video-trial", type=int, metavar="N",
                   help="render the N-th trial (0-based, in plan order) to trialN.mp4 in --plots (or here)")
    p.add_argument("--sweep", action="store_true",
                   help="success against perception error 0..3 cm / 0..15 deg (with the baseline)")
    p.add_argument("--resume", metavar="REPORT",
                   help="keep the trials of this earlier --json report (same seed, perception error and "
                        "--params) and run only the missing ones, e.g. after Ctrl-C, to go from 50 to 100, "
                        "or with --baseline to add the baseline's column")
    p.add_argument("--sweep-levels", default="0,0.5,1,1.5,2,2.5,3",
                   help="position error levels [cm] of the sweep; orientation = 5 deg per cm")


def parse_error(args: argparse.Namespace) -> dict[str, Any]:
    err = dict(PAPER_ERROR)
    if args.perception_error:
        try:
            user = json.loads(args.perception_error)
        except json.JSONDecodeError as exc:
            raise SystemExit(f"--perception-error: not JSON ({exc})") from None
        if not isinstance(user, dict):
            raise SystemExit("--perception-error: expected a JSON object")
        err.update(user)
    exact = args.perceive == "exact"
    surface = args.surface_error if args.surface_error is not None else (0.0 if exact else 0.005)
    err.setdefault("surface_height_m", [0.0, float(surface)])
    if args.surface_error is not None:
        err["surface_height_m"] = [0.0, float(args.surface_error)]
    err.setdefault("shape_m", args.shape_error if args.shape_error is not None else (0.0 if exact else 0.002))
    if args.shape_error is not None:
        err["shape_m"] = float(args.shape_error)
    if args.mass_unknown and exact:
        raise SystemExit("--mass-unknown: the exact model has the masses (use --perceive parts or box)")
    err.setdefault("mass_known", not args.mass_unknown)
    err.setdefault("model", args.perceive)
    if args.surface_tilt_error:
        err["surface_tilt_deg"] = [0.0, float(args.surface_tilt_error)]
    from grasp_hal.sim_driver.perception_model import PerceptionError

    try:  # refused here, not at every trial's reset once the robots are up
        PerceptionError.from_dict(err)
    except ValueError as exc:
        flags = "--perception-error/--surface-error/--surface-tilt-error/--shape-error/--mass-unknown/--perceive"
        raise SystemExit(f"{flags}: {exc}") from None
    return err


def objects_of(args: argparse.Namespace) -> list[tuple[str, Any]]:
    from grasp_hal.sim_driver.object_files import load_object_file
    from grasp_hal.sim_driver.objects import get_object

    out: list[tuple[str, Any]] = []
    for name in args.object or ([] if args.object_file else LIBRARY_DEFAULT):
        out.append((get_object(name).name, name))
    if args.object_file:
        for spec in load_object_file(args.object_file):
            out.append((spec.name, spec.to_dict()))
    return out


def main(args: argparse.Namespace) -> int:
    from grasp_hal.services.client import Client

    if args.trials < 1 or args.workers < 1:
        print("eval: --trials and --workers must be >= 1", file=sys.stderr)
        return 2
    try:  # refused here, not by every robot's launch
        driver_config_of(args.driver, args.bus)
    except ConfigError as exc:
        print(f"eval: {exc}", file=sys.stderr)
        return 2
    if args.driver != "sim" and args.bus != "emulator":
        print(f"eval: --driver {args.driver}: trials need a simulated world (--driver sim, or --driver "
              "barrett --bus emulator)", file=sys.stderr)
        return 2
    if args.in_process and args.driver != "sim":
        print("eval: --in-process runs the sim driver on the loopback; not with --driver "
              f"{args.driver}", file=sys.stderr)
        return 2
    try:
        objects = objects_of(args)
        err = parse_error(args)
    except (ValueError, SystemExit) as exc:
        print(f"eval: {exc}", file=sys.stderr)
        return 2
    params = None
    if args.params:
        from grasp_hal.control.params import ParamError
        from grasp_hal.control.primitives.pick_place import stage_params
        from grasp_hal.services.configs import load_json_arg

        try:  # refused here, with the field named, not at every trial
            params = load_json_arg(args.params, "--params")
            stage_params(params)
        except (ConfigError, ParamError) as exc:
            print(f"eval: --params: {exc}", file=sys.stderr)
            return 2
    if args.sweep:
        try:
            levels = [float(x) for x in args.sweep_levels.split(",")]
        except ValueError:
            print("eval: --sweep-levels: expected numbers like 0,1,2,3", file=sys.stderr)
            return 2
        if any(not 0 <= x <= 3 for x in levels):
            print("eval: --sweep-levels: each level in 0..3 cm", file=sys.stderr)
            return 2
        specs = []
        for lv in levels:
            e = {**err, "position_m": [lv / 100, lv / 100], "orientation_deg": [5 * lv, 5 * lv]}
            for sp in plan(objects, args.trials, args.seed, e, True, params):
                specs.append(dataclasses.replace(sp, name=f"{sp.name}@{lv:g}cm"))
    else:
        specs = plan(objects, args.trials, args.seed, err, args.baseline, params)
    if args.video_trial is not None:
        if not 0 <= args.video_trial < len(specs):
            print(f"eval: --video-trial: {args.video_trial} outside 0..{len(specs) - 1}", file=sys.stderr)
            return 2
        folder = Path(args.plots or ".")
        folder.mkdir(parents=True, exist_ok=True)
        path = str((folder / f"trial{args.video_trial}.mp4").resolve())
        specs[args.video_trial] = dataclasses.replace(specs[args.video_trial], video=path)
    config = {"objects": [n for n, _ in objects], "trials": args.trials, "seed": args.seed,
              "split": split_of(args.seed),
              "perception_error": err,
              "perception": {"model": err["model"], "shape_error_m": err["shape_m"],
                             "surface_error_m": err["surface_height_m"][1], "mass_known": err["mass_known"]},
              "baseline": args.baseline, "params": params, "workers": args.workers,
              "command_latency": DEFAULT_COMMAND_LATENCY if args.command_latency is None else args.command_latency,
              "latency_jitter": args.latency_jitter,
              "controller_rate": args.controller_rate or 1.0 / CONTROL_PERIOD, "commit": commit(),
              "driver": args.driver if args.bus is None else f"{args.driver} --bus {args.bus}"}
    if args.watchdog is not None:
        config["watchdog"] = args.watchdog
    if args.sweep:
        config["sweep"] = True
    kept: list = []
    if args.resume:
        try:
            old = resume.load(args.resume)
            kept = resume.kept_trials(old, config, specs, args.resume)
        except resume.ResumeError as exc:
            print(f"eval: {exc}", file=sys.stderr)
            return 2
        done = {(r.name, r.index, r.baseline) for r in kept}
        specs = [s for s in specs if (s.name, s.index, s.baseline) not in done]
        config["resumed_from"] = {"report": str(args.resume), "trials": len(kept),
                                  "commit": old["config"].get("commit", "unknown")}
        print(f"eval: {len(kept)} trials kept from {args.resume}, {len(specs)} to run", file=sys.stderr)

    def run(endpoint: str, expect: int) -> list:
        with Client(connect=[endpoint], connect_timeout=20.0) as c:
            robots = discover(c, wait_for=expect, timeout=60.0)
        if not robots:
            raise SystemExit(f"eval: no robot alive behind {endpoint}")
        config["robots"] = robots
        with Client(connect=[endpoint], robot=robots[0], connect_timeout=10.0) as c:
            st = c.driver_status()  # the latency the robots run with (theirs, with --connect)
        config["command_latency"] = st.get("command_latency", 0.0)
        config["latency_jitter"] = st.get("latency_jitter", 0.0)
        if st.get("controller_period"):
            config["controller_rate"] = round(1.0 / st["controller_period"], 6)
        t0 = time.monotonic()
        res = run_all(lambda r: Client(connect=[endpoint], robot=r, connect_timeout=10.0), robots, specs,
                      Progress(len(specs)), timeout=args.timeout)
        wall = time.monotonic() - t0
        if len(res) < len(specs):
            config["interrupted"] = True
            print(f"eval: interrupted after {len(res)} of {len(specs)} trials; reporting those", file=sys.stderr)
        config["trials_wall_s"] = wall
        config["trials_per_minute"] = 60.0 * len(res) / wall if wall > 0 else 0.0
        if args.plots:  # fetch one trial's time series before the robots go away
            # a controller keeps its newest 20 goals: take one of the last trials run,
            # a success if there is one
            order = {(s.name, s.index, s.baseline): i for i, s in enumerate(specs)}
            recent = sorted((r for r in res if not r.baseline and r.goal_id),
                            key=lambda r: -order.get((r.name, r.index, r.baseline), 0))[:6]
            last_exc: Exception | None = None
            for r in sorted(recent, key=lambda r: not r.success):
                with Client(connect=[endpoint], robot=r.robot, connect_timeout=10.0) as c:
                    try:
                        series_box.append(c.series(r.goal_id).get("series", {}))
                        break
                    except Exception as exc:
                        last_exc = exc
            if not series_box and last_exc is not None:
                print(f"eval: could not fetch the time series: {last_exc}", file=sys.stderr)
        return res

    series_box: list = []

    if not specs:
        results = []  # everything was in the resumed report
    elif args.in_process:
        from grasp_hal.evaluation.in_process import run_all_in_process

        config["robots"], config["in_process"] = [], True
        t0 = time.monotonic()
        results = run_all_in_process(specs, args.workers, config["command_latency"], config["latency_jitter"],
                                     args.controller_rate, Progress(len(specs)), watchdog=args.watchdog)
        config["trials_wall_s"] = wall = time.monotonic() - t0
        config["trials_per_minute"] = 60.0 * len(results) / wall if wall > 0 else 0.0
    elif args.connect:
        results = run(args.connect, 1)
    else:
        from grasp_hal.evaluation.stacks import Stacks

        log = None if args.verbose else str(Path(args.json).with_suffix(".log") if args.json else
                                            Path(tempfile.gettempdir()) / f"grasp-hal-eval-{os.getpid()}.log")
        if log:
            print(f"eval: the robots' logs go to {log} (--verbose: to the terminal)", file=sys.stderr)
        with Stacks(args.workers, extra=latency_flags(args), log=log, driver=driver_flags(args)) as st:
            results = run(st.endpoint, args.workers)
    if kept:  # the report reads as one run's: sorted like run_all sorts
        results = sorted(kept + results, key=lambda r: (r.name, r.index, r.baseline))
    report = build_report(results, config)
    if args.sweep:
        report["sweep"] = sweep_of(report)
    if series_box:
        report["series"] = series_box[0]
    print(markdown(report))
    print(f"\n{len(results)} trials on {len(config.get('robots', []))} robot(s) in "
          f"{config.get('trials_wall_s', 0.0):.0f} s: {config.get('trials_per_minute', 0.0):.1f} trials per minute")
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1, default=_plain))
    if args.plots:
        write_plots(report, Path(args.plots), args)
    return 1 if config.get("interrupted") else 0  # a partial report is not a finished run


def _plain(o: Any) -> Any:
    """numpy scalars and arrays to JSON."""
    if hasattr(o, "tolist"):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def sweep_of(report: dict[str, Any]) -> dict[str, Any]:
    """Success rate per error level, ours and the baseline (pooled over objects)."""
    out: dict[str, list[dict[str, Any]]] = {"ours": [], "baseline": []}
    levels: dict[float, list[dict[str, Any]]] = {}
    for o in report["objects"]:
        lv = float(o["name"].rsplit("@", 1)[1].removesuffix("cm"))
        levels.setdefault(lv, []).append(o)
    for lv in sorted(levels):
        for key in ("ours", "baseline"):
            rows = [o if key == "ours" else o.get("baseline", {}) for o in levels[lv]]
            n = sum(r.get("trials", 0) for r in rows)
            k = sum(r.get("successes", 0) for r in rows)
            out[key].append({"position_m": lv / 100, "orientation_deg": 5 * lv, "trials": n,
                             "successes": k, "success_rate": k / n if n else 0.0})
    return out


def write_plots(report: dict[str, Any], folder: Path, args: argparse.Namespace) -> None:
    from grasp_hal.evaluation.plots import grasp_plot, landing_plot, success_bars

    folder.mkdir(parents=True, exist_ok=True)
    success_bars(report, folder / "success.png")
    if "sweep" in report:
        from grasp_hal.evaluation.plots import sweep_plot

        sweep_plot(report["sweep"], folder / "sweep.png")
    series = report.get("series")
    if series:
        landing_plot(series, folder / "landing.png")
        grasp_plot(series, folder / "grasping.png")


def cmd_eval(args: argparse.Namespace) -> int:
    def handler(signum: int, _frame: Any) -> None:
        raise KeyboardInterrupt

    # Ctrl-C or a kill keeps the trials done (evaluation.runner): installed explicitly,
    # since a shell starting the run in the background hands it SIGINT ignored
    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
    return main(args)


def cmd_replay(args: argparse.Namespace) -> int:
    from grasp_hal.services.recorder import read

    if not Path(args.file).is_file():
        print(f"grasp-hal replay: {args.file}: no such file", file=sys.stderr)
        return 2
    topics = read(args.file)
    summary: dict[str, Any] = {}
    for topic, msgs in topics.items():
        t = [m[0] for m in msgs]
        rate = (len(t) - 1) / ((t[-1] - t[0]) * 1e-9) if len(t) > 1 and t[-1] > t[0] else None
        summary[topic] = {"messages": len(msgs), "rate_hz": rate}
    events = [m for _, m in topics.get("events", [])]
    print(json.dumps({"file": args.file, "topics": summary, "events": events if args.events else len(events)},
                     indent=2, allow_nan=False, default=str))
    if args.plot:
        from grasp_hal.evaluation.plots import replay_plot

        out = replay_plot(topics, Path(args.plot))
        print(f"grasp-hal replay: wrote {out}", file=sys.stderr)
    return 0


def add_commands(sub: Any) -> None:
    """`eval` and `replay`, added to the `grasp-hal` sub-parsers `sub`."""
    p = sub.add_parser("eval", help="randomized repeatability trials through the service (Table 1)")
    add_arguments(p)
    p.set_defaults(fn=cmd_eval)

    from grasp_hal.evaluation.compare import add_command as add_compare

    add_compare(sub)

    p = sub.add_parser("replay", help="print (or plot) an MCAP recording")
    p.add_argument("file")
    p.add_argument("--plot", metavar="FILE.png", help="plot joint positions, strains and wrist force")
    p.add_argument("--events", action="store_true", help="print every primitive event")
    p.set_defaults(fn=cmd_replay)
