"""What a primitive is: the types between the engine and the primitives.

A primitive is a generator that receives each state and yields an `Action`
(a hand velocity screw through Eq. 1-2, joint velocities, or a hold, plus a hand
command) and returns an `Outcome`; it works in a `Context` (the robot model, the
OSC, the perceived scene, its time series). The engine (`control.engine`) runs
one; the primitives (`control.primitives`) import these types, not the engine.
"""

from __future__ import annotations

from collections.abc import Callable, Generator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from grasp_hal.control.osc import OperationalSpaceController
from grasp_hal.hal.hand import HandCommand
from grasp_hal.hal.messages import StateMsg
from grasp_hal.robot_model.dynamics import RobotModel


@dataclass
class Action:
    """What a primitive wants this tick.

    Attributes:
        xdot: hand velocity screw (v [m/s], w [rad/s]) in the base frame, or None to hold.
        dq: joint velocities [rad/s] to track instead (Eq. 2 alone), when `xdot` is None.
        point: the point whose velocity `xdot` is [m] (default: the palm centre).
        hand: a hand command, or None to keep the last one.
        load: a force [N, base frame] the arm must supply at the wrist F/T sensor beyond
            its own model (a held payload's weight, as the wrist measures it), added to
            the computed torque as J^T load; None = none.
        perceive: ask the perception source to look again, at this tick's state; the
            fresh scene replaces the goal's `Context.perception` between two ticks if it
            comes while `Context.look_open` (primitives.perceiving.look_again), and is dropped otherwise.
    """

    xdot: np.ndarray | None = None
    dq: np.ndarray | None = None
    point: np.ndarray | None = None
    hand: HandCommand | None = None
    load: np.ndarray | None = None
    perceive: bool = False


@dataclass
class Outcome:
    success: bool
    stage: str
    reason: str = ""
    metrics: dict[str, Any] = field(default_factory=dict)


@dataclass
class Context:
    """What a primitive may use: the robot model, the OSC, the perceived scene, a recorder."""

    robot: RobotModel
    osc: OperationalSpaceController
    perception: dict[str, Any] | None
    series: dict[str, list[Any]]
    dt: float
    memory: dict[str, Any] = field(default_factory=dict)  # shared between the stages of a sequence
    last_t: float = 0.0  # robot time of the newest state the primitive was sent [s]
    look_open: bool = False  # a fresh look (Action.perceive) may replace `perception` now
    #: the metrics so far (a sequence keeps its own here, updated as its stages end) and the
    #: strain watches in use: a goal that ends early (aborted by the driver, cancelled, a
    #: bug) still reports them, its largest strain change above all
    progress: dict[str, Any] = field(default_factory=dict)
    watches: list[Any] = field(default_factory=list)

    def watch(self, w: Any) -> Any:
        """Register a strain watch (anything with `max_delta`, 3 counts); returns it."""
        self.watches.append(w)
        return w

    def metrics_so_far(self) -> dict[str, Any]:
        """The reply's metrics of a goal that did not end by itself."""
        m = dict(self.progress)
        spans = [np.asarray(w.max_delta, float) for w in self.watches]
        if spans:
            m["max_strain_delta"] = np.maximum.reduce(
                [np.asarray(m.get("max_strain_delta", [0.0] * 3), float), *spans]).tolist()
        return m

    def record(self, stage: str | None = None, **values: Any) -> None:
        """Add to this tick's row of the stage's time series (a call with `t` starts a row).

        The series is {stage: {column: [values...]}}, columns aligned on `t`
        (None where a column had no value that tick).
        """
        stage = stage or self.memory.get("_stage", "misc")
        self.memory["_stage"] = stage
        cols = self.series.setdefault(stage, {})
        rows = len(cols.get("t", []))
        if "t" in values:
            rows += 1
        for k, v in values.items():
            col = cols.setdefault(k, [])
            col.extend([None] * (rows - 1 - len(col)))
            if len(col) < rows:
                col.append(v.tolist() if isinstance(v, np.ndarray) else v)


#: A primitive's generator: it yields actions, receives each state, returns its outcome.
Prim = Generator[Action, StateMsg, Outcome]

PrimitiveFn = Callable[[Context, dict[str, Any]], Prim]
