"""Zenoh configuration of every process: mode, endpoints, multicast off.

Multicast scouting is always off unless asked for (it does not work in
containers or CI); processes meet through explicit ``tcp/127.0.0.1:PORT``
endpoints. An optional JSON5 file (TLS, auth, ...) is loaded first; the
explicit settings here override it.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import zenoh

MODES = ("peer", "client", "router")
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"


class ZenohConfigError(ValueError):
    """A Zenoh setting is wrong; the message names it."""


@dataclass(frozen=True)
class ZenohConfig:
    """How a process joins the Zenoh network.

    Attributes:
        mode: ``peer``, ``client`` or ``router``.
        listen: endpoints to listen on, e.g. ``tcp/127.0.0.1:7447``.
        connect: endpoints to connect to.
        multicast: enable multicast scouting (off unless asked).
        config_file: a JSON5 Zenoh config loaded before the settings above.
    """

    mode: str = "client"
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = (DEFAULT_ENDPOINT,)
    multicast: bool = False
    config_file: str | None = None
    extra: tuple[tuple[str, str], ...] = field(default=())  # (key, JSON5 value)

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ZenohConfigError(f"zenoh.mode: {self.mode!r} is not one of {list(MODES)}")
        for name in ("listen", "connect"):
            eps = getattr(self, name)
            if isinstance(eps, str):
                eps = (eps,)
            eps = tuple(eps)
            for ep in eps:
                if not isinstance(ep, str) or "/" not in ep:
                    raise ZenohConfigError(
                        f"zenoh.{name}: {ep!r} is not an endpoint like 'tcp/127.0.0.1:7447'"
                    )
            object.__setattr__(self, name, eps)
        if self.config_file is not None and not Path(self.config_file).is_file():
            raise ZenohConfigError(f"zenoh.config_file: {self.config_file!r} is not a file")

    def with_(self, **changes: object) -> ZenohConfig:
        return replace(self, **changes)  # type: ignore[arg-type]

    def build(self) -> zenoh.Config:
        """The zenoh.Config for these settings."""
        try:
            cfg = zenoh.Config.from_file(self.config_file) if self.config_file else zenoh.Config()
        except Exception as exc:  # zenoh raises ZError for a bad file
            raise ZenohConfigError(f"zenoh.config_file: {self.config_file}: {exc}") from None
        settings: list[tuple[str, str]] = [
            ("mode", json.dumps(self.mode)),
            ("scouting/multicast/enabled", json.dumps(bool(self.multicast))),
        ]
        if (
            self.listen or self.mode == "client"
        ):  # a client listens on nothing, whatever the file says
            settings.append(("listen/endpoints", json.dumps(list(self.listen))))
        if self.connect:
            settings.append(("connect/endpoints", json.dumps(list(self.connect))))
        settings.extend(self.extra)
        for key, value in settings:
            try:
                cfg.insert_json5(key, value)
            except Exception as exc:
                raise ZenohConfigError(f"zenoh: cannot set {key} = {value}: {exc}") from None
        return cfg


def open_session(config: ZenohConfig) -> zenoh.Session:
    """Open a session; close it (``with`` or ``close()``) or the interpreter hangs at exit.

    Raises:
        ConnectionError: a client could not reach any of its connect endpoints.
    """
    try:
        return zenoh.open(config.build())
    except zenoh.ZError as exc:
        where = ", ".join(config.connect) or "(no endpoint)"
        raise ConnectionError(
            f"zenoh: cannot open a {config.mode} session to {where}: {exc}"
        ) from None


def local_endpoints(listen: Sequence[str]) -> tuple[str, ...]:
    """The endpoints a local child should connect to, for a listener's endpoints:
    ``tcp/0.0.0.0:7447`` and ``tcp/[::]:7447`` become ``tcp/127.0.0.1:7447``."""
    out = []
    for ep in listen:
        proto, _, addr = ep.partition("/")
        host, _, port = addr.rpartition(":")
        if host in ("0.0.0.0", "[::]", "", "localhost"):
            host = "127.0.0.1"
        out.append(f"{proto}/{host}:{port}")
    return tuple(out)


def free_port() -> int:
    """A TCP port free on the loopback interface now (for tests and `demo`)."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])
