"""Record a robot's state, commands, perception and primitive events to MCAP.

Messages are written unchunked and the file is flushed every second, so a
SIGKILL of any process (this one included) loses at most the last second: an
MCAP reader streams the records that are on disk even without the footer.
Payloads are stored as JSON (decoded from the wire's msgpack) so Foxglove and
the `mcap` library read them without a custom decoder; beside them, channels in
Foxglove's schemas (`services.foxglove`: joint states, the palm's and the
perceived object's frames) that its panels plot and show as they are.

Run as ``python -m grasp_hal.services.recorder --robot wam0 --connect tcp/127.0.0.1:7447 --out run.mcap``.
"""

from __future__ import annotations

import argparse
import json
import signal
import threading
import time
from pathlib import Path
from typing import Any

import msgpack
from mcap.writer import Writer

from grasp_hal.hal.messages import decode_reply
from grasp_hal.services import foxglove
from grasp_hal.services.keys import Keys
from grasp_hal.services.zenoh_config import ZenohConfig, open_session

FLUSH_PERIOD_S = 1.0
TOPICS = ("state", "command", "perception", "events")


def _to_json(payload: bytes) -> bytes:
    try:
        obj = msgpack.unpackb(payload, raw=False)
    except Exception:
        try:
            obj = json.loads(payload)
        except Exception:
            obj = {"raw_hex": payload.hex()}
    return json.dumps(obj, default=str).encode()


class Recorder:
    def __init__(self, out: str | Path, robot: str) -> None:
        self.file = open(out, "wb")  # noqa: SIM115 - closed in close()
        self.writer = Writer(self.file, use_chunking=False, compression=None)  # type: ignore[arg-type]
        self.writer.start(profile="", library="grasp-hal")
        schema = self.writer.register_schema("grasp_hal/msg", "jsonschema", b'{"type": "object"}')
        self.keys = Keys(robot)
        self.channels = {t: self.writer.register_channel(f"/{robot}/{t}", "json", schema) for t in TOPICS}
        fox = {n: self.writer.register_schema(n, "jsonschema", foxglove.schema_bytes(n)) for n in foxglove.SCHEMAS}
        self.channels["joint_states"] = self.writer.register_channel(
            f"/{robot}/joint_states", "json", fox["foxglove.JointStates"])
        self.channels["tf"] = self.writer.register_channel(f"/{robot}/tf", "json", fox["foxglove.FrameTransforms"])
        self.palm = foxglove.PalmFrames()
        self.lock = threading.Lock()
        self.count = 0
        self.last_flush = time.monotonic()
        self.closed = False

    def write(self, topic: str, payload: bytes) -> None:
        now = time.time_ns()
        data = _to_json(payload)
        extra: list[tuple[str, dict[str, Any]]] = []
        try:
            obj = json.loads(data)
            if topic == "state" and isinstance(obj, dict) and "arm" in obj:
                extra = [("joint_states", foxglove.joint_states(obj, now)), ("tf", self.palm.transforms(obj, now))]
            elif topic == "perception":
                tf = foxglove.perceived_transforms(obj, now)
                extra = [("tf", tf)] if tf else []
        except (KeyError, TypeError, ValueError):  # not a well-formed message: its JSON copy only
            extra = []
        with self.lock:
            if self.closed:
                return
            self.writer.add_message(self.channels[topic], log_time=now, data=data, publish_time=now,
                                    sequence=self.count)
            self.count += 1
            for channel, msg in extra:
                self.writer.add_message(self.channels[channel], log_time=now, data=json.dumps(msg).encode(),
                                        publish_time=now, sequence=self.count)
                self.count += 1
            if time.monotonic() - self.last_flush >= FLUSH_PERIOD_S:
                self.flush()

    def metadata(self, name: str, values: dict[str, Any]) -> None:
        """An MCAP metadata record (string values), e.g. the loop's timing."""
        with self.lock:
            if not self.closed:
                self.writer.add_metadata(name, {k: json.dumps(v) for k, v in values.items()})

    def flush(self) -> None:
        self.file.flush()
        self.last_flush = time.monotonic()

    def close(self) -> None:
        with self.lock:
            if not self.closed:
                self.closed = True
                self.writer.finish()
                self.file.close()


def main(out: str, robot: str, connect: list[str], stop: threading.Event | None = None,
         config_file: str | None = None, connect_timeout: float = 30.0) -> int:
    stop = stop or threading.Event()
    cfg = ZenohConfig(mode="client", connect=tuple(connect), config_file=config_file)
    deadline = time.monotonic() + connect_timeout
    while True:  # the router may still be starting
        try:
            session = open_session(cfg)
            break
        except ConnectionError:
            if time.monotonic() > deadline or stop.is_set():
                raise
            time.sleep(0.2)
    rec = Recorder(out, robot)
    with session:
        subs = []
        for topic in TOPICS:
            key = getattr(rec.keys, topic, None) or f"{rec.keys.prefix}/{topic}"

            def cb(sample: Any, topic: str = topic) -> None:
                rec.write(topic, sample.payload.to_bytes())

            subs.append(session.declare_subscriber(key, cb))
        threading.Thread(target=_record_timing, args=(session, rec, stop), daemon=True).start()
        while not stop.wait(FLUSH_PERIOD_S):
            with rec.lock:
                rec.flush()
        for s in subs:
            s.undeclare()
    rec.close()
    return 0


#: The driver's settings a recording names (metadata record ``driver``).
TIMING_FIELDS = ("clock", "control_period", "controller_period", "state_every", "command_latency", "latency_ticks",
                 "latency_jitter", "watchdog")


def _record_timing(session: Any, rec: Recorder, stop: threading.Event, timeout: float = 60.0) -> None:
    """Ask the driver for its clock and modelled command latency once it answers, and
    write them into the recording's metadata."""
    deadline = time.monotonic() + timeout
    while not stop.is_set() and time.monotonic() < deadline:
        try:
            for r in session.get(rec.keys.driver_status, timeout=1.0):
                if r.ok is not None:
                    st = decode_reply(r.ok.payload.to_bytes())
                    rec.metadata("driver", {k: st.get(k) for k in ("driver", *TIMING_FIELDS)})
                    return
        except Exception:  # the router may not be up yet
            pass
        stop.wait(0.5)


def cli(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="grasp-hal-recorder")
    p.add_argument("--robot", default="wam0")
    p.add_argument("--connect", action="append", default=None)
    p.add_argument("--out", required=True)
    p.add_argument("--config", help="JSON5 Zenoh config (credentials)")
    a = p.parse_args(argv)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    return main(a.out, a.robot, a.connect or ["tcp/127.0.0.1:7447"], stop, a.config)


def read(path: str | Path) -> dict[str, list[tuple[int, dict[str, Any]]]]:
    """Every message by topic as (log_time ns, decoded JSON), from a finished or a
    crashed recording."""
    from mcap.records import Channel, Message
    from mcap.stream_reader import StreamReader

    out: dict[str, list[tuple[int, dict[str, Any]]]] = {}
    channels: dict[int, str] = {}
    with open(path, "rb") as f:
        try:
            for rec in StreamReader(f, skip_magic=False).records:
                if isinstance(rec, Channel):
                    channels[rec.id] = rec.topic.rsplit("/", 1)[-1]
                elif isinstance(rec, Message):
                    out.setdefault(channels.get(rec.channel_id, "?"), []).append(
                        (rec.log_time, json.loads(rec.data)))
        except Exception:  # a torn last record after a crash: keep what was read
            pass
    return out


def read_metadata(path: str | Path) -> dict[str, dict[str, Any]]:
    """The recording's metadata records by name, values decoded (e.g. ``driver``: its
    clock and modelled command latency)."""
    from mcap.records import Metadata
    from mcap.stream_reader import StreamReader

    out: dict[str, dict[str, Any]] = {}
    with open(path, "rb") as f:
        try:
            for rec in StreamReader(f, skip_magic=False).records:
                if isinstance(rec, Metadata):
                    out[rec.name] = {k: json.loads(v) for k, v in rec.metadata.items()}
        except Exception:  # a crashed recording ends mid-record: keep what was read
            pass
    return out


if __name__ == "__main__":
    raise SystemExit(cli())
