"""Every Zenoh key expression of the service, under ``grasp/<robot>/``.

One place so that the driver, the controller, the supervisor and the clients
cannot disagree. See services/README.md for the payload of each key.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

DEFAULT_ROBOT = "wam0"
ROOT = "grasp"
_ROBOT_ID = re.compile(r"^[A-Za-z0-9_-]{1,64}$")
#: The processes that declare an ``alive/<process>`` liveliness token.
PROCESSES = ("driver", "controller", "supervisor")


class KeyExprError(ValueError):
    """A robot id or a name would make an invalid or wildcard key expression."""


def check_name(what: str, name: str) -> str:
    if not isinstance(name, str) or not _ROBOT_ID.match(name):
        raise KeyExprError(
            f"{what}: {name!r} is not allowed; use 1-64 letters, digits, '_' or '-'"
            " (no '/', '*', '$', '?', '#')"
        )
    return name


@dataclass(frozen=True)
class Keys:
    """The key expressions of one robot.

    Attributes:
        robot: the robot id, the second chunk of every key (default ``wam0``).
    """

    robot: str = DEFAULT_ROBOT

    def __post_init__(self) -> None:
        check_name("robot", self.robot)

    @property
    def prefix(self) -> str:
        return f"{ROOT}/{self.robot}"

    def _k(self, suffix: str) -> str:
        return f"{self.prefix}/{suffix}"

    # ---- topics
    @property
    def state(self) -> str:
        """Driver -> all: msgpack StateMsg, every control tick."""
        return self._k("state")

    @property
    def command(self) -> str:
        """Controller -> driver: msgpack CommandMsg answering a state seq."""
        return self._k("command")

    @property
    def perception(self) -> str:
        """Driver -> controller: the perceived scene of a reset (topic);
        also the controller's queryable returning the latest one."""
        return self._k("perception")

    @property
    def perceive(self) -> str:
        """Queryable of the perception source (the sim driver here): look again; the
        reply is a fresh perceived scene, also published on `perception`."""
        return self._k("perceive")

    @property
    def events(self) -> str:
        """Controller -> all: msgpack goal events ({"event": "started"|"finished", ...})."""
        return self._k("events")

    @property
    def estop(self) -> str:
        """E-stop: driver and supervisor queryable, and a topic the driver listens to."""
        return self._k("estop")

    # ---- controller queryables
    def primitive(self, name: str) -> str:
        return self._k(f"primitive/{check_name('primitive', name)}")

    @property
    def primitive_any(self) -> str:
        return self._k("primitive/*")

    @property
    def cancel(self) -> str:
        return self._k("cancel")

    @property
    def controller_status(self) -> str:
        return self._k("controller/status")

    def series(self, goal_id: str) -> str:
        return self._k(f"series/{check_name('goal_id', goal_id)}")

    @property
    def series_any(self) -> str:
        return self._k("series/*")

    # ---- driver queryables
    @property
    def arm(self) -> str:
        return self._k("arm")

    @property
    def hold(self) -> str:
        return self._k("hold")

    @property
    def driver_status(self) -> str:
        return self._k("driver/status")

    @property
    def driver_perception(self) -> str:
        """The driver's copy of the latest perceived scene (a restarted controller fetches it)."""
        return self._k("driver/perception")

    @property
    def sim_reset(self) -> str:
        return self._k("sim/reset")

    @property
    def sim_fault(self) -> str:
        return self._k("sim/fault")

    @property
    def sim_video(self) -> str:
        """Sim: start ({"path": FILE.mp4, "fps": 30}) or stop ({"stop": true}) an offscreen video."""
        return self._k("sim/video")

    @property
    def sim_object_pose(self) -> str:
        return self._k("sim/object_pose")

    # ---- supervisor
    @property
    def health(self) -> str:
        return self._k("health")

    # ---- liveliness
    def alive(self, process: str) -> str:
        if process not in PROCESSES:
            raise KeyExprError(f"alive: unknown process {process!r}; one of {list(PROCESSES)}")
        return self._k(f"alive/{process}")

    @property
    def alive_any(self) -> str:
        return self._k("alive/*")

    def topic(self, name: str) -> str:
        """A topic by its short name (for `grasp-hal echo`)."""
        topics = {
            "events": self.events,
            "state": self.state,
            "command": self.command,
            "perception": self.perception,
            "estop": self.estop,
        }
        if name not in topics:
            raise KeyExprError(f"topic: unknown {name!r}; one of {sorted(topics)}")
        return topics[name]
