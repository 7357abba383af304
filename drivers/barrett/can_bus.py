"""The CAN bus: an abstraction (send a frame, receive with a timeout) and SocketCAN.

The WAM's bus is classic CAN at 1 Mbit/s with 11-bit ids and no remote frames,
so that is all `CanFrame` carries. `SocketCanBus` opens a Linux SocketCAN
interface by name; it checks up front that the interface exists, is a CAN
interface and is up, and raises `ConfigurationError` saying how to fix it
otherwise: a driver that silently talks to nothing is worse than one that
refuses to start.
"""

from __future__ import annotations

import abc
import os
import socket
import struct
import time
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType

from drivers.barrett.errors import CanBusError
from drivers.barrett.protocol import CAN_SFF_MASK, GROUP_MASK
from hal.errors import ConfigurationError

#: Environment variable naming the CAN interface when the config does not.
ENV_CAN_INTERFACE = "GRASP_HAL_CAN_INTERFACE"
#: Where Linux lists network interfaces.
SYSFS_NET = Path("/sys/class/net")
#: ``ARPHRD_CAN`` (linux/if_arp.h): the ``type`` of a CAN interface in sysfs.
ARPHRD_CAN = 280
#: ``IFF_UP`` (linux/if.h) in the interface's ``flags``.
IFF_UP = 0x1
#: Longest interface name (``IFNAMSIZ`` - 1).
IFNAME_MAX = 15

# struct can_frame (linux/can.h): u32 can_id, u8 len, 3 pad bytes, 8 data bytes.
_CAN_FRAME = struct.Struct("=IB3x8s")
_CAN_EFF_FLAG = 0x80000000
_CAN_RTR_FLAG = 0x40000000
_CAN_ERR_FLAG = 0x20000000


@dataclass(frozen=True)
class CanFrame:
    """A classic CAN data frame with an 11-bit id.

    Attributes:
        can_id: the arbitration id, 0..0x7FF.
        data: 0..8 payload bytes.
    """

    can_id: int
    data: bytes = b""

    def __post_init__(self) -> None:
        if not 0 <= self.can_id <= CAN_SFF_MASK:
            raise ValueError(f"CanFrame.can_id: {self.can_id:#x} outside 0..0x7ff")
        if len(self.data) > 8:
            raise ValueError(f"CanFrame.data: {len(self.data)} bytes, at most 8")
        object.__setattr__(self, "data", bytes(self.data))


class CanBus(abc.ABC):
    """A CAN bus the driver owns: one sender, one receiver, no threads."""

    #: What the bus is, for messages (e.g. the interface name).
    name: str = "can"

    @abc.abstractmethod
    def send(self, frame: CanFrame) -> None:
        """Queue one frame for transmission.

        Raises:
            CanBusError: the frame could not be queued (bus off, interface down).
        """

    @abc.abstractmethod
    def recv(self, timeout: float) -> CanFrame | None:
        """The next received frame, or None if none arrives within `timeout` [s]."""

    def close(self) -> None:  # noqa: B027 - optional hook, a no-op by default
        """Release the bus; later calls are errors of the implementation's choosing."""

    def __enter__(self) -> CanBus:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def how_to_choose(name: str, bring_up: bool = True) -> str:
    """The hint appended to every "no such bus" message.

    Args:
        name: the interface that was asked for.
        bring_up: also say how to bring a CAN interface of that name up.
    """
    choose = f"the driver config `can_interface` / env {ENV_CAN_INTERFACE}"
    if not bring_up:
        return f"Choose the WAM's CAN interface with {choose}"
    return (
        f"Connect the WAM's CAN adapter and bring it up "
        f"(`ip link set {name} up type can bitrate 1000000`), or choose another with {choose}"
    )


def check_interface(name: str, sysfs: Path = SYSFS_NET) -> None:
    """Check that `name` is an existing CAN interface that is up.

    Args:
        name: the interface name, e.g. ``can0``.
        sysfs: where the interfaces are listed (tests point it elsewhere).

    Raises:
        ConfigurationError: the interface is missing, not CAN, or down; the
            message says where it looked and how to fix it.
    """
    path = sysfs / name
    if not path.exists():
        raise ConfigurationError(
            f"barrett driver: CAN interface {name!r} not found (looked for {path}). "
            + how_to_choose(name)
        )
    try:
        kind = int((path / "type").read_text().strip())
        flags = int((path / "flags").read_text().strip(), 16)
    except (OSError, ValueError) as e:
        raise ConfigurationError(
            f"barrett driver: cannot read {path}/type and flags to check CAN interface "
            f"{name!r}: {e}. " + how_to_choose(name)
        ) from e
    if kind != ARPHRD_CAN:
        raise ConfigurationError(
            f"barrett driver: interface {name!r} exists but is not a CAN interface "
            f"({path}/type is {kind}, CAN is {ARPHRD_CAN}). " + how_to_choose(name, bring_up=False)
        )
    if not flags & IFF_UP:
        raise ConfigurationError(
            f"barrett driver: CAN interface {name!r} exists but is down ({path}/flags "
            f"{flags:#x} has no IFF_UP). " + how_to_choose(name)
        )


def pack_frame(frame: CanFrame) -> bytes:
    """The ``struct can_frame`` bytes of `frame`."""
    return _CAN_FRAME.pack(frame.can_id, len(frame.data), frame.data.ljust(8, b"\0"))


def unpack_frame(raw: bytes) -> CanFrame | None:
    """The frame in ``struct can_frame`` bytes, or None for frames the WAM never sends.

    Extended-id, remote and error frames are dropped: the pucks use none of them.
    """
    can_id, length, data = _CAN_FRAME.unpack(raw[: _CAN_FRAME.size])
    if can_id & (_CAN_EFF_FLAG | _CAN_RTR_FLAG | _CAN_ERR_FLAG):
        return None
    return CanFrame(can_id & CAN_SFF_MASK, data[: min(length, 8)])


def _only_replies(sock: socket.socket) -> None:
    """Let the kernel drop what the driver would: everything but group-addressed data frames.

    Every puck reply goes to a feedback group (the 0x400 bit of the id set), so
    ``id & mask == 0x400 & mask`` with the group bit and the extended/remote
    flags in the mask passes exactly the standard data frames to groups.
    """
    level = getattr(socket, "SOL_CAN_RAW", None)
    option = getattr(socket, "CAN_RAW_FILTER", None)
    if level is None or option is None:
        return
    mask = GROUP_MASK | _CAN_EFF_FLAG | _CAN_RTR_FLAG
    sock.setsockopt(level, option, struct.pack("=II", GROUP_MASK, mask))


class SocketCanBus(CanBus):
    """A Linux SocketCAN raw socket bound to one interface.

    Use `SocketCanBus.open(name)`, which checks the interface first.
    """

    def __init__(self, sock: socket.socket, name: str) -> None:
        self._sock = sock
        self.name = name

    @classmethod
    def open(cls, name: str, sysfs: Path = SYSFS_NET) -> SocketCanBus:
        """Open interface `name` (e.g. ``can0``).

        Raises:
            ConfigurationError: no such CAN interface, it is down, the platform has
                no SocketCAN, or binding the socket fails.
        """
        check_interface(name, sysfs)
        af_can = getattr(socket, "AF_CAN", None)
        can_raw = getattr(socket, "CAN_RAW", None)
        if af_can is None or can_raw is None:
            raise ConfigurationError(
                f"barrett driver: this Python has no SocketCAN (socket.AF_CAN), needed to "
                f"open CAN interface {name!r}; the driver runs on Linux only"
            )
        try:
            sock = socket.socket(af_can, socket.SOCK_RAW, can_raw)
        except OSError as e:
            raise ConfigurationError(
                f"barrett driver: cannot open a SocketCAN socket for {name!r}: "
                f"{os.strerror(e.errno) if e.errno else e} (is the kernel's can_raw module "
                f"loaded? `modprobe can_raw`)"
            ) from e
        try:
            _only_replies(sock)
            sock.bind((name,))
        except OSError as e:
            sock.close()
            raise ConfigurationError(
                f"barrett driver: cannot bind a CAN socket to {name!r}: "
                f"{os.strerror(e.errno) if e.errno else e}. " + how_to_choose(name)
            ) from e
        return cls(sock, name)

    def send(self, frame: CanFrame) -> None:
        try:
            self._sock.send(pack_frame(frame))
        except OSError as e:
            # ENOBUFS: the tx queue is full (bus off or nobody acks); ENETDOWN: link down.
            raise CanBusError(f"{self.name}: send of id {frame.can_id:#05x} failed: {e}") from e

    def recv(self, timeout: float) -> CanFrame | None:
        deadline = time.monotonic() + max(0.0, timeout)
        while True:
            self._sock.settimeout(max(0.0, deadline - time.monotonic()))
            try:
                raw = self._sock.recv(_CAN_FRAME.size)
            except (TimeoutError, BlockingIOError):
                return None
            except OSError as e:
                raise CanBusError(f"{self.name}: receive failed: {e}") from e
            frame = unpack_frame(raw)
            if frame is not None:
                return frame
            # A dropped error/remote frame: keep waiting, but no longer than asked.

    def close(self) -> None:
        self._sock.close()
