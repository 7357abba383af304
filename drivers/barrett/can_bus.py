"""The CAN bus: an abstraction (send a frame, receive with a timeout) over python-can.

The WAM's bus is classic CAN at 1 Mbit/s with 11-bit ids and no remote frames,
so that is all `CanFrame` carries. `open_bus` opens a python-can backend by
name (``socketcan``/``can0``, ``pcan``/``PCAN_USBBUS1``, ``virtual``/any name)
and wraps it in `PythonCanBus`. It checks up front what can be checked: a
SocketCAN interface must exist, be CAN and be up; a backend whose vendor
library is missing fails at once. Either raises `ConfigurationError` saying how
to fix it: a driver that silently talks to nothing is worse than one that
refuses to start.

`open_provider` opens a bus that is not an adapter but a provider
(`BUS_PROVIDERS`), e.g. ``emulator``, the emulated WAM of
``sim_driver.wam_emulator`` on a python-can ``virtual`` channel: imported by
name only when asked for, as `hal.driver.DRIVERS` does, so the driver never
imports a simulator.
"""

from __future__ import annotations

import abc
import importlib
import time
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

import can

from grasp_hal.drivers.barrett.errors import CanBusError
from grasp_hal.drivers.barrett.protocol import CAN_SFF_MASK, GROUP_MASK
from grasp_hal.hal.errors import ConfigurationError

#: Environment variable naming the CAN interface (channel) when the config does not.
ENV_CAN_INTERFACE = "GRASP_HAL_CAN_INTERFACE"
#: Where Linux lists network interfaces.
SYSFS_NET = Path("/sys/class/net")
#: ``ARPHRD_CAN`` (linux/if_arp.h): the ``type`` of a CAN interface in sysfs.
ARPHRD_CAN = 280
#: ``IFF_UP`` (linux/if.h) in the interface's ``flags``.
IFF_UP = 0x1
#: Longest interface name (``IFNAMSIZ`` - 1).
IFNAME_MAX = 15
#: The WAM's bit rate [bit/s]; passed to backends that set it themselves.
WAM_BITRATE = 1_000_000
#: Backends whose bit rate is not ours to set: SocketCAN's is set with `ip link`,
#: the rest have none.
NO_BITRATE_BACKENDS = frozenset({"socketcan", "virtual", "socketcand", "udp_multicast"})
#: How long a send may wait for room in the adapter's transmit queue [s]; a full
#: queue means bus-off or nobody acknowledging, and waiting longer helps no one.
SEND_TIMEOUT = 0.005
#: Bus names that are providers ("module:callable" returning a `can.BusABC`), not backends.
BUS_PROVIDERS: dict[str, str] = {
    "emulator": "grasp_hal.sim_driver.wam_emulator.bus:EmulatedWamBus",
}
#: What to install when a backend's vendor library or module is missing.
BACKEND_FIX: dict[str, str] = {
    "pcan": "install PEAK-System's PCAN-Basic library (Linux: libpcanbasic; Windows: the "
    "PCAN driver) and plug in the PCAN-USB adapter",
    "kvaser": "install Kvaser CANlib (Linux: linuxcan) and plug in the Kvaser adapter",
    "ixxat": "install the IXXAT VCI driver",
    "vector": "install Vector's XL Driver Library",
    "slcan": "pip install pyserial",
    "serial": "pip install pyserial",
    "gs_usb": "pip install gs_usb",
}
#: Only standard data frames to a group pass: every puck reply goes to a feedback group.
REPLY_FILTER = [{"can_id": GROUP_MASK, "can_mask": GROUP_MASK, "extended": False}]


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


def to_message(frame: CanFrame) -> can.Message:
    """The python-can message of `frame` (standard id, data frame)."""
    return can.Message(arbitration_id=frame.can_id, data=frame.data, is_extended_id=False)


def from_message(msg: can.Message) -> CanFrame | None:
    """The frame of a python-can message, or None for frames the WAM never sends.

    Extended-id, remote, error and CAN FD frames are dropped: the pucks use none of them.
    """
    if msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame or msg.is_fd:
        return None
    if not 0 <= msg.arbitration_id <= CAN_SFF_MASK or len(msg.data) > 8:
        return None
    return CanFrame(msg.arbitration_id, bytes(msg.data))


class PythonCanBus(CanBus):
    """A `CanBus` on a python-can `can.BusABC`; closing it shuts the python-can bus down.

    Use `open_bus` to open one from config; this wraps a bus already open.

    Args:
        bus: the python-can bus.
        name: what the bus is, for messages (e.g. ``socketcan can0``).
        send_timeout: longest wait for room in the transmit queue [s].
    """

    def __init__(self, bus: can.BusABC, name: str, send_timeout: float = SEND_TIMEOUT) -> None:
        self._bus = bus
        self.name = name
        self._send_timeout = send_timeout

    @property
    def raw(self) -> can.BusABC:
        """The python-can bus underneath (for what the abstraction does not cover)."""
        return self._bus

    def send(self, frame: CanFrame) -> None:
        try:
            self._bus.send(to_message(frame), timeout=self._send_timeout)
        except (can.CanError, OSError) as e:
            # a full transmit queue (bus off, nobody acks) or a link gone down
            raise CanBusError(f"{self.name}: send of id {frame.can_id:#05x} failed: {e}") from e

    def recv(self, timeout: float) -> CanFrame | None:
        deadline = time.monotonic() + max(0.0, timeout)
        while True:
            try:
                msg = self._bus.recv(max(0.0, deadline - time.monotonic()))
            except (can.CanError, OSError) as e:
                raise CanBusError(f"{self.name}: receive failed: {e}") from e
            if msg is None:
                return None
            frame = from_message(msg)
            if frame is not None:
                return frame
            # A dropped error/remote frame: keep waiting, but no longer than asked.

    def close(self) -> None:
        self._bus.shutdown()


# ------------------------------------------------------------- opening


def how_to_choose(name: str, bring_up: bool = True) -> str:
    """The hint appended to every "no such bus" message.

    Args:
        name: the interface that was asked for.
        bring_up: also say how to bring a CAN interface of that name up.
    """
    choose = (
        f"the driver config `can_interface` / env {ENV_CAN_INTERFACE} "
        f"(and `can_backend` for a non-SocketCAN adapter)"
    )
    if not bring_up:
        return f"Choose the WAM's CAN interface with {choose}"
    return (
        f"Connect the WAM's CAN adapter and bring it up "
        f"(`ip link set {name} up type can bitrate 1000000`), or choose another with {choose}"
    )


def check_interface(name: str, sysfs: Path = SYSFS_NET) -> None:
    """Check that `name` is an existing SocketCAN interface that is up.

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


def open_bus(backend: str, channel: str, sysfs: Path = SYSFS_NET) -> PythonCanBus:
    """Open the WAM's bus: python-can backend `backend` on `channel`.

    Args:
        backend: a python-can interface (``socketcan``, ``pcan``, ``virtual``, ...).
        channel: the backend's channel (``can0``, ``PCAN_USBBUS1``, ...).
        sysfs: where SocketCAN interfaces are listed (tests point it elsewhere).

    Raises:
        ConfigurationError: no such interface, it is down, the backend or its
            vendor library is missing, or opening fails; the message names the
            backend, the channel and the fix.
    """
    if backend == "socketcan":
        check_interface(channel, sysfs)
    kwargs: dict[str, Any] = {"can_filters": REPLY_FILTER}
    if backend not in NO_BITRATE_BACKENDS:
        kwargs["bitrate"] = WAM_BITRATE
    what = f"{backend} channel {channel!r}"
    try:
        bus = can.Bus(interface=backend, channel=channel, **kwargs)
    except Exception as e:  # noqa: BLE001 - backends raise anything (OSError, NameError, ...)
        raise ConfigurationError(_open_failure(backend, channel, e)) from e
    return PythonCanBus(bus, what)


def _open_failure(backend: str, channel: str, e: Exception) -> str:
    head = f"barrett driver: cannot open CAN {backend} channel {channel!r}: {e}"
    if backend not in can.VALID_INTERFACES:
        return (
            f"{head}. `can_backend` must be a python-can interface, one of "
            f"{sorted(can.VALID_INTERFACES)}"
        )
    if backend == "socketcan":
        return f"{head} (is the kernel's can_raw module loaded? `modprobe can_raw`). " + (
            how_to_choose(channel)
        )
    fix = BACKEND_FIX.get(backend, f"see python-can's documentation of the {backend!r} interface")
    return f"{head}. The {backend} backend needs its vendor library and adapter: {fix}"


def open_provider(name: str, **options: Any) -> PythonCanBus:
    """Open the bus of provider `name` (a key of `BUS_PROVIDERS`) with its keyword options.

    Raises:
        ConfigurationError: the provider's module cannot be imported, or the
            provider refuses the options.
    """
    module_name, _, attr = BUS_PROVIDERS[name].partition(":")
    try:
        factory = getattr(importlib.import_module(module_name), attr)
    except ImportError as e:
        raise ConfigurationError(
            f"barrett driver: bus {name!r} needs {module_name}, which cannot be imported "
            f"({e}); is the package installed (pip install -e .)?"
        ) from e
    try:
        bus = factory(**options)
    except TypeError as e:  # an unknown option
        raise ConfigurationError(f"barrett driver: bus {name!r}: bad can_bus_options ({e})") from e
    return PythonCanBus(bus, f"{name} {bus.channel_info}")
