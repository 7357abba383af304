"""A fake WAM behind a python-can bus, for testing the Barrett driver without hardware.

`FakeBarrettBus` is a `can.BusABC` that answers like the pucks do (libbarrett's
framing, as in drivers.barrett.protocol): GETs to a node or group get one reply
per puck, on the feedback group libbarrett expects; SETs change the puck's
properties; packed torques land in `torques`. The safety module ignores ESTOP
-> IDLE and IDLE -> ACTIVE, as the real one does. Replies are queued at once;
`recv` waits its timeout only when nothing is queued, as a real bus would. The
driver sees it through `PythonCanBus`, the same wrapper a real adapter gets.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from typing import Any

import can
import numpy as np
import pytest

from grasp_hal.drivers.barrett import protocol as pr
from grasp_hal.drivers.barrett.can_bus import CanFrame, PythonCanBus, from_message, to_message
from grasp_hal.drivers.barrett.conversions import WAM7_J2MP
from grasp_hal.drivers.barrett.driver import BarrettDriver
from grasp_hal.drivers.barrett.safety import SafetyMode

M = pr.MotorProp
S = pr.SafetyProp

GROUPS: dict[int, tuple[int, ...]] = {
    pr.Group.WHOLE_BUS: (*pr.ARM_NODES, pr.FT_NODE, *pr.HAND_NODES),
    pr.Group.LOWER_WAM: pr.ARM_NODES[:4],
    pr.Group.UPPER_WAM: pr.ARM_NODES[4:],
    pr.Group.WAM: pr.ARM_NODES,
    pr.Group.HAND: pr.HAND_NODES,
}
#: Slightly different IPNM per puck, so a mix-up between pucks shows.
IPNMS = {n: 2700 + 10 * i for i, n in enumerate((*pr.ARM_NODES, *pr.HAND_NODES))}
FORBIDDEN = {
    (SafetyMode.ESTOP, SafetyMode.IDLE),
    (SafetyMode.ESTOP, SafetyMode.ACTIVE),
    (SafetyMode.IDLE, SafetyMode.ACTIVE),
}


class FakeBarrettBus(can.BusABC):
    """Pucks 1-7 and 11-14, the F/T (8) and the safety module (10)."""

    name = "fakecan0"

    def __init__(self) -> None:
        super().__init__(channel=self.name)
        self.channel_info = self.name
        self.props: dict[int, dict[int, int]] = {}
        for n in (*pr.ARM_NODES, *pr.HAND_NODES):
            hand = n in pr.HAND_NODES
            role = (pr.ROLE_BHAND | pr.RO_STRAIN) if hand else pr.ROLE_TATER | 0x100
            self.props[n] = {
                M.VERS: 200,
                M.ROLE: role,
                M.STAT: pr.PuckStatus.READY,
                M.MODE: pr.MotorMode.IDLE,
                M.CTS: 4096,
                M.IPNM: IPNMS[n],
                M.P: 0,
                M.SG: 2048,
            }
        self.props[pr.FT_NODE] = {pr.FtProp.STAT: pr.PuckStatus.READY}
        self.props[pr.SAFETY_NODE] = {
            S.VERS: 150,
            S.ROLE: pr.ROLE_SAFETY,
            S.STAT: pr.PuckStatus.READY,
            S.MODE: SafetyMode.IDLE,
            S.ZERO: 1,
        }
        self.secondary: dict[int, int | None] = {n: None for n in pr.HAND_NODES}
        self.ft_force = (0, 0, 0)
        self.ft_torque = (0, 0, 0)
        self.ft_accel = (0, 0, 0)
        self.silent: set[int] = set()
        self.wakeable = True
        self.torques: dict[int, int] = {}
        self.sent: list[CanFrame] = []
        self.sets: list[tuple[int, int, int]] = []  # (node, prop, value) of every SET
        self.tares = 0
        self.safety_requests: list[tuple[SafetyMode, SafetyMode]] = []
        self.closed = False
        self._rx: deque[CanFrame] = deque()

    # ------------------------------------------------------------ helpers

    def set_joint_positions(self, q: Iterable[float]) -> None:
        """Put the arm pucks' encoders where joint angles `q` [rad] put them."""
        counts = 4096 / (2 * np.pi) * (WAM7_J2MP @ np.asarray(list(q)))
        for n, c in zip(pr.ARM_NODES, counts, strict=True):
            self.props[n][M.P] = int(round(c))

    def torque_frames(self) -> list[CanFrame]:
        ids = {pr.node_bus_id(pr.Group.LOWER_WAM), pr.node_bus_id(pr.Group.UPPER_WAM)}
        return [f for f in self.sent if f.can_id in ids]

    def sets_to(self, node: int, prop: int) -> list[int]:
        return [v for n, p, v in self.sets if n == node and p == prop]

    # ---------------------------------------------------------- can.BusABC

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        assert not self.closed, "send on a closed bus"
        frame = from_message(msg)
        assert frame is not None, f"the driver sent a frame the WAM never sees: {msg}"
        self.sent.append(frame)
        _, to = pr.decode_bus_id(frame.can_id)
        targets = GROUPS.get(to, (to,))
        data = frame.data
        if len(data) == 1:
            for n in targets:
                self._reply(n, data[0] & pr.PROPERTY_MASK)
            return
        assert data[0] & pr.SET_MASK, f"neither GET nor SET: {data!r}"
        if to in (pr.Group.LOWER_WAM, pr.Group.UPPER_WAM):
            _, values = pr.unpack_torques(data, len(targets))
            self.torques.update(zip(targets, values, strict=True))
            return
        prop, value = pr.decode_property_reply(data)
        for n in targets:
            self._set(n, prop, value)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        if self._rx:
            return to_message(self._rx.popleft()), False
        if timeout:
            time.sleep(timeout)  # nothing will come: the fake answers at once or never
        return None, False

    def shutdown(self) -> None:
        self.closed = True
        super().shutdown()

    # ----------------------------------------------------------- internals

    def _set(self, node: int, prop: int, value: int) -> None:
        self.sets.append((node, prop, value))
        if node == pr.FT_NODE and prop == pr.FtProp.FT and value == 0:
            self.tares += 1
            return
        if node == pr.SAFETY_NODE and prop == S.MODE:
            cur, new = SafetyMode(self.props[node][S.MODE]), SafetyMode(value)
            self.safety_requests.append((cur, new))
            if (cur, new) in FORBIDDEN:
                return  # the real module ignores these
        if prop == M.STAT and value == pr.PuckStatus.READY and not self.wakeable:
            return
        self.props.setdefault(node, {})[prop] = value

    def _reply(self, node: int, prop: int) -> None:
        if node in self.silent or node not in self.props:
            return
        props = self.props[node]
        if node == pr.FT_NODE and prop == pr.FtProp.FT:
            self._push(node, pr.Group.FT_FORCE, pr.encode_triplet(self.ft_force))
            self._push(node, pr.Group.FT_TORQUE, pr.encode_triplet(self.ft_torque))
        elif node == pr.FT_NODE and prop == pr.FtProp.A:
            self._push(node, pr.Group.FT_ACCEL, pr.encode_triplet(self.ft_accel))
        elif node != pr.SAFETY_NODE and node != pr.FT_NODE and prop == M.P:
            payload = pr.encode_position(props[M.P], self.secondary.get(node))
            self._push(node, pr.Group.MOTOR_POSITION, payload)
        else:
            self._push(node, pr.Group.OTHER, pr.encode_property_reply(prop, props.get(prop, 0)))

    def _push(self, node: int, group: int, data: bytes) -> None:
        self._rx.append(CanFrame(pr.encode_bus_id(node, group), data))


class FakeClock:
    """A clock that moves only when told [s]."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t

    def advance(self, dt: float) -> None:
        self.t += dt


@pytest.fixture
def fake_bus() -> Iterator[FakeBarrettBus]:
    bus = FakeBarrettBus()
    yield bus
    if not bus.closed:
        bus.shutdown()  # as python-can wants of every bus (it warns otherwise)


@pytest.fixture
def clock() -> FakeClock:
    return FakeClock()


#: Short hand/safety polls so a few cycles visit every slot.
FAST = {"hand_period": 0.008, "safety_period": 0.008, "wake_up_time": 0.0}


@pytest.fixture
def make_driver(fake_bus: FakeBarrettBus, clock: FakeClock) -> Callable[..., BarrettDriver]:
    def make(**config: Any) -> BarrettDriver:
        bus = PythonCanBus(fake_bus, fake_bus.name)
        return BarrettDriver(bus=bus, clock=clock, sleep=lambda s: None, **{**FAST, **config})

    return make


@pytest.fixture
def configured(make_driver: Callable[..., BarrettDriver]) -> BarrettDriver:
    d = make_driver()
    d.configure()
    return d


@pytest.fixture
def active(configured: BarrettDriver, fake_bus: FakeBarrettBus) -> BarrettDriver:
    fake_bus.props[pr.SAFETY_NODE][S.MODE] = SafetyMode.ACTIVE  # a person pressed Shift+Activate
    configured.activate()
    return configured
