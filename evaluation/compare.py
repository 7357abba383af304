"""`grasp-hal compare A.json B.json`: are two evaluation reports the same trials?

Trial by trial (object, index, baseline or not), every field of the trial compared
for equality to the last digit, except those that are not the trial's outcome: the
wall time, the goal's id and the robot that ran it. A refactor that must change no
trial shows it with two reports of the same seeds, before and after.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

#: Fields of a trial that describe how it was run, not what happened.
NOT_OUTCOME = frozenset({"wall_s", "goal_id", "robot"})


def _trials(report: dict[str, Any]) -> dict[tuple[str, int, bool], dict[str, Any]]:
    return {(t["name"], int(t["index"]), bool(t["baseline"])): t for t in report["trials"]}


def differences(a: dict[str, Any], b: dict[str, Any]) -> list[str]:
    """What differs between the trials of reports `a` and `b` (empty: the same trials)."""
    ta, tb = _trials(a), _trials(b)
    out = [f"{k[0]} trial {k[1]}{' (baseline)' if k[2] else ''}: only in the first report"
           for k in sorted(ta.keys() - tb.keys())]
    out += [f"{k[0]} trial {k[1]}{' (baseline)' if k[2] else ''}: only in the second report"
            for k in sorted(tb.keys() - ta.keys())]
    for k in sorted(ta.keys() & tb.keys()):
        x, y = ta[k], tb[k]
        for f in sorted((x.keys() | y.keys()) - NOT_OUTCOME):
            if x.get(f) != y.get(f):
                out.append(f"{k[0]} trial {k[1]}: {f} {x.get(f)!r} != {y.get(f)!r}")
    return out


def main(args: Any) -> int:
    try:
        a, b = (json.loads(Path(p).read_text(encoding="utf-8")) for p in (args.first, args.second))
        diff = differences(a, b)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        print(f"grasp-hal compare: not two evaluation reports ({type(exc).__name__}: {exc})", file=sys.stderr)
        return 2
    n = len(_trials(a))
    if diff:
        print("\n".join(diff))
        print(f"grasp-hal compare: {len(diff)} difference(s) over {n} trials "
              f"({a['config'].get('commit', '?')} vs {b['config'].get('commit', '?')})", file=sys.stderr)
        return 1
    print(f"the same {n} trials to the last digit ({a['config'].get('commit', '?')} and "
          f"{b['config'].get('commit', '?')})")
    return 0


def add_command(sub: Any) -> None:
    p = sub.add_parser("compare", help="are two evaluation reports the same trials, to the last digit?")
    p.add_argument("first", metavar="A.json")
    p.add_argument("second", metavar="B.json")
    p.set_defaults(fn=main)
