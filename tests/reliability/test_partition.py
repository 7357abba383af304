"""A network partition between the driver's host and the controller's host.

Built on this machine with network namespaces (root): the driver runs in one
namespace, the controller in another, each joined to the root namespace by a
veth pair; a Zenoh router runs in the root namespace and both are its clients
(the supervisor's `--child-mode client` topology, processes started by hand
with `ip netns exec`). A link is cut with `ip link set ... down` inside a
namespace, then brought back.

The addresses live only inside the namespaces made here (10.231.N.0/30,
10.232.N.0/30, N from the test's pid): no traffic leaves the machine.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

import pytest
from _reliability import ROOT, StateLog, figure, is_mode, run_rearmed, wait_gone

from grasp_hal.hal.messages import Mode
from grasp_hal.services.client import Client
from grasp_hal.services.zenoh_config import free_port

ROUTER = """
import json, signal, sys, threading, zenoh
cfg = zenoh.Config()
cfg.insert_json5("mode", json.dumps("router"))
cfg.insert_json5("scouting/multicast/enabled", "false")
cfg.insert_json5("listen/endpoints", json.dumps([sys.argv[1]]))
stop = threading.Event()
signal.signal(signal.SIGTERM, lambda *a: stop.set())
with zenoh.open(cfg):
    print("router up", flush=True)
    stop.wait()
"""


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, text=True, timeout=10)


@dataclass
class Hosts:
    tag: str
    subnets: dict[str, int]  # host -> second octet of its /30
    n: int
    procs: dict[str, subprocess.Popen] = field(default_factory=dict)
    logs: dict[str, Path] = field(default_factory=dict)

    def ns(self, host: str) -> str:
        return f"grh-{host}-{self.tag}"

    def router_ip(self, host: str) -> str:
        return f"10.{self.subnets[host]}.{self.n}.1"

    def link(self, host: str, up: bool) -> None:
        _ip("netns", "exec", self.ns(host), "ip", "link", "set", "eth0", "up" if up else "down")


@pytest.fixture
def hosts(tmp_path: Path) -> Iterator[Hosts]:
    h = Hosts(tag=str(os.getpid() % 100000), subnets={"drv": 231, "ctl": 232}, n=os.getpid() % 250)
    made: list[str] = []
    try:
        _ip("netns", "add", h.ns("drv"))
        made.append(h.ns("drv"))
    except (subprocess.CalledProcessError, FileNotFoundError, PermissionError) as exc:
        msg = getattr(exc, "stderr", "") or str(exc)
        pytest.skip(f"network namespaces are not available here (ip netns add: {msg.strip()})")
    try:
        _ip("netns", "add", h.ns("ctl"))
        made.append(h.ns("ctl"))
        for host in ("drv", "ctl"):
            ns, outer = h.ns(host), f"gr{host[0]}{h.tag}"
            base = f"10.{h.subnets[host]}.{h.n}"
            _ip("link", "add", outer, "type", "veth", "peer", "name", "eth0", "netns", ns)
            _ip("addr", "add", f"{base}.1/30", "dev", outer)
            _ip("link", "set", outer, "up")
            _ip("netns", "exec", ns, "ip", "addr", "add", f"{base}.2/30", "dev", "eth0")
            _ip("netns", "exec", ns, "ip", "link", "set", "eth0", "up")
            _ip("netns", "exec", ns, "ip", "link", "set", "lo", "up")
        yield h
    finally:
        for p in h.procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        left = wait_gone([p.pid for p in h.procs.values()], 5.0)
        for pid in left:
            os.kill(pid, signal.SIGKILL)
        for p in h.procs.values():
            try:
                p.wait(5)
            except subprocess.TimeoutExpired:
                pass
        for ns in made:  # removes the veth pairs with them
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=10)


def _start(h: Hosts, tmp: Path, name: str, argv: list[str], ns: str | None) -> None:
    log = tmp / f"{name}.log"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    cmd = (["ip", "netns", "exec", ns] if ns else []) + argv
    with open(log, "w") as err:
        h.procs[name] = subprocess.Popen(
            cmd, stdout=err, stderr=err, stdin=subprocess.DEVNULL, cwd=ROOT, env=env,
            start_new_session=True,
        )
    h.logs[name] = log


def _node(module: str, cfg: dict) -> list[str]:
    return [sys.executable, "-m", module, "--json", json.dumps(cfg), "--log", "INFO"]


def _hold_logged_at(log: Path, after: float) -> float | None:
    """Wall time of the driver's first logged ->hold after `after` (its log's clock)."""
    for line in log.read_text().splitlines():
        m = re.match(r"(\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d{3}) .*mode active -> hold", line)
        if m:
            t = datetime.strptime(m.group(1), "%Y-%m-%d %H:%M:%S,%f").timestamp()
            if t >= after - 0.002:
                return t
    return None


def test_partition_holds_the_driver_and_recovers(hosts, tmp_path):
    h = hosts
    port = free_port()
    router = ["nice", "-n", "-10", sys.executable, "-c", ROUTER, f"tcp/0.0.0.0:{port}"]
    _start(h, tmp_path, "router", router, None)
    for host, module, extra in (
        ("drv", "grasp_hal.services.driver_node", {"driver": {"core": {"clock": "realtime"}}, "nice": -10}),
        ("ctl", "grasp_hal.services.controller_node", {"nice": -10}),
    ):
        z = {"mode": "client", "listen": [], "connect": [f"tcp/{h.router_ip(host)}:{port}"]}
        _start(h, tmp_path, host, _node(module, {**extra, "zenoh": z}), h.ns(host))
    c = Client(connect=[f"tcp/127.0.0.1:{port}"], connect_timeout=15)
    log = StateLog(c.session)
    try:
        assert c.wait_alive(["driver", "controller"], timeout=30), c.alive()
        deadline = time.monotonic() + 20
        while c.driver_status()["received"] == 0:  # the loop is closed through the router
            assert time.monotonic() < deadline, "no command reaches the driver"
            time.sleep(0.05)
        results = {}
        for cut in ("ctl", "drv"):
            for _attempt in range(3):  # a loaded machine may hold before the cut: re-arm
                c.arm()
                log.wait(is_mode(Mode.ACTIVE), timeout=5, start=len(log))
                time.sleep(0.3)
                if log.latest().state.mode == Mode.ACTIVE:
                    break
            n0 = len(log)
            cut_wall, cut_at = time.time(), time.monotonic()
            h.link(cut, up=False)
            ip_ms = (time.monotonic() - cut_at) * 1e3  # the `ip` command itself
            if cut == "ctl":  # the driver stays in sight: watch it hold
                _, held = log.wait(is_mode(Mode.HOLD), timeout=5, start=n0)
                ms = (held.at - cut_at) * 1e3
                reason = held.state.reason
            time.sleep(1.0)
            h.link(cut, up=True)
            back = time.monotonic()
            deadline = back + 15
            while True:  # the driver answers again (the TCP link resumes within the lease)
                try:
                    st = c.driver_status(timeout=1.0)
                    if st["seq"] > 0 and c.wait_state(timeout=1.0):
                        break
                except Exception:
                    pass
                assert time.monotonic() < deadline, "the driver did not come back"
            recovered_s = time.monotonic() - back
            if cut == "drv":  # out of sight during the cut: its log and state tell
                assert st["mode"] == "hold", st
                reason = st["reason"]
                logged = _hold_logged_at(h.logs["drv"], cut_wall)
                assert logged is not None, h.logs["drv"].read_text()[-2000:]
                ms = (logged - cut_wall) * 1e3
            results[cut] = (ms, reason, recovered_s, ip_ms)
            assert reason.startswith("watchdog: no command for"), reason
            assert int(reason.split()[4]) <= 20, reason  # the 10 ms time-out, a tick or two late
            # recovery: a re-arm works, and a primitive runs through the router
            reply = run_rearmed(c, "hand", {"inner": [1.0, 1.0, 1.0]})
            assert reply["success"] is True, (cut, reply["stage"], reply["reason"])
        for cut, (ms, reason, rec, ip_ms) in results.items():
            figure(
                f"partition: {'controller' if cut == 'ctl' else 'driver'}'s link cut -> HOLD",
                f"{ms:.0f} ms from issuing the cut (the ip command took {ip_ms:.0f} ms; "
                f"{reason!r}); link back: answering after {rec:.2f} s, re-arm and "
                "a primitive work",
                "netns + veth, Zenoh router between, clients",
            )
        assert results["ctl"][0] < 50, results
    finally:
        log.close()
        c.close()
