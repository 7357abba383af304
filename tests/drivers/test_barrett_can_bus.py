"""The driver's CAN bus over python-can: frames, interface checks, opening backends."""

from __future__ import annotations

import time
import uuid
from pathlib import Path

import can
import pytest

from grasp_hal.drivers.barrett.can_bus import (
    CanFrame,
    PythonCanBus,
    check_interface,
    from_message,
    open_bus,
    to_message,
)
from grasp_hal.drivers.barrett.driver import BarrettDriver
from grasp_hal.drivers.barrett.errors import CanBusError
from grasp_hal.hal.errors import ConfigurationError

# ----------------------------------------------------------------- frames


def test_can_frame_validation_and_message_round_trip() -> None:
    f = CanFrame(0x466, bytes([0x88, 0, 2, 0, 0, 0]))
    msg = to_message(f)
    assert msg.arbitration_id == 0x466 and not msg.is_extended_id and msg.dlc == 6
    assert from_message(msg) == f
    with pytest.raises(ValueError, match="can_id"):
        CanFrame(0x800)
    with pytest.raises(ValueError, match="at most 8"):
        CanFrame(1, bytes(9))


@pytest.mark.parametrize(
    "kind",
    [
        {"is_extended_id": True},
        {"is_remote_frame": True},
        {"is_error_frame": True},
        {"is_fd": True, "data": bytes(12)},
    ],
)
def test_extended_remote_error_and_fd_frames_are_dropped(kind: dict[str, object]) -> None:
    kw: dict[str, object] = {"arbitration_id": 0x12, "data": b"\x01", "is_extended_id": False}
    assert from_message(can.Message(**{**kw, **kind})) is None  # type: ignore[arg-type]


# ------------------------------------------------------- interface checks


def fake_iface(root: Path, name: str, kind: int, flags: int) -> None:
    d = root / name
    d.mkdir()
    (d / "type").write_text(f"{kind}\n")
    (d / "flags").write_text(f"{flags:#x}\n")


def test_missing_interface_says_where_it_looked_and_how_to_choose(tmp_path: Path) -> None:
    with pytest.raises(ConfigurationError) as e:
        check_interface("can7", tmp_path)
    msg = str(e.value)
    assert "'can7' not found" in msg and str(tmp_path / "can7") in msg
    assert "ip link set can7 up type can bitrate 1000000" in msg
    assert "can_interface" in msg and "GRASP_HAL_CAN_INTERFACE" in msg


def test_interface_that_is_not_can_or_is_down(tmp_path: Path) -> None:
    fake_iface(tmp_path, "eth9", 1, 0x1003)
    fake_iface(tmp_path, "can1", 280, 0x80)
    fake_iface(tmp_path, "can2", 280, 0xC1)
    with pytest.raises(ConfigurationError, match="'eth9' exists but is not a CAN interface"):
        check_interface("eth9", tmp_path)
    with pytest.raises(ConfigurationError, match="'can1' exists but is down"):
        check_interface("can1", tmp_path)
    check_interface("can2", tmp_path)  # up and CAN: fine


# ---------------------------------------------------------------- opening


def test_socketcan_open_of_a_missing_interface_fails_fast() -> None:
    start = time.monotonic()
    with pytest.raises(ConfigurationError, match="nonexistent0.*ip link set nonexistent0 up"):
        open_bus("socketcan", "nonexistent0")
    assert time.monotonic() - start < 1.0


def test_socketcan_down_interface_is_refused_before_python_can(tmp_path: Path) -> None:
    fake_iface(tmp_path, "can3", 280, 0x80)
    with pytest.raises(ConfigurationError, match="'can3' exists but is down.*bitrate 1000000"):
        open_bus("socketcan", "can3", tmp_path)


def test_socketcan_open_past_the_checks_still_fails_as_configuration(tmp_path: Path) -> None:
    # sysfs says "CAN and up", but the kernel has no such interface (or no CAN at all).
    fake_iface(tmp_path, "vcanfake9", 280, 0x1)
    with pytest.raises(ConfigurationError, match="socketcan channel 'vcanfake9'.*can_raw"):
        open_bus("socketcan", "vcanfake9", tmp_path)


def test_a_missing_backend_library_names_the_backend_and_the_fix(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    def no_library(**kwargs: object) -> can.BusABC:
        raise OSError("pcanbasic library not found.")  # what python-can 4.6 raises

    monkeypatch.setattr(can, "Bus", no_library)
    with pytest.raises(ConfigurationError) as e:
        open_bus("pcan", "PCAN_USBBUS1")
    msg = str(e.value)
    assert "pcan channel 'PCAN_USBBUS1'" in msg and "pcanbasic library not found" in msg
    assert "PCAN-Basic" in msg


def test_pcan_without_its_library_on_this_machine() -> None:
    try:
        open_bus("pcan", "PCAN_USBBUS1").close()
    except ConfigurationError as e:
        assert "pcan channel 'PCAN_USBBUS1'" in str(e) and "PCAN-Basic" in str(e)
    else:
        pytest.skip("a PCAN adapter is installed and plugged in here")


def test_pcan_gets_the_wams_bitrate_and_socketcan_does_not(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    calls: list[dict[str, object]] = []
    real_bus = can.Bus

    def recording_bus(**kwargs: object) -> can.BusABC:
        calls.append(kwargs)
        return real_bus(interface="virtual", channel=f"t-{uuid.uuid4().hex}")

    monkeypatch.setattr(can, "Bus", recording_bus)
    open_bus("pcan", "PCAN_USBBUS1").close()
    fake_iface(tmp_path, "can4", 280, 0x1)
    open_bus("socketcan", "can4", tmp_path).close()  # its bitrate is set with `ip link`
    assert calls[0]["interface"] == "pcan" and calls[0]["bitrate"] == 1_000_000
    assert calls[1]["interface"] == "socketcan" and "bitrate" not in calls[1]
    assert calls[1]["can_filters"] == [{"can_id": 0x400, "can_mask": 0x400, "extended": False}]


def test_an_unknown_backend_lists_the_known_ones() -> None:
    with pytest.raises(ConfigurationError, match=r"cannot open CAN nope.*one of \[.*'pcan'"):
        open_bus("nope", "x")


# -------------------------------------------------------- send and receive


@pytest.fixture
def virtual_pair() -> tuple[PythonCanBus, can.BusABC]:
    channel = f"test-{uuid.uuid4().hex}"
    bus = open_bus("virtual", channel)
    peer = can.Bus(interface="virtual", channel=channel)
    yield bus, peer
    bus.close()
    peer.shutdown()


def test_virtual_send_and_recv_keep_only_replies(virtual_pair) -> None:
    bus, peer = virtual_pair
    reply = CanFrame(0x466, bytes([0x88, 0, 2, 0, 0, 0]))
    peer.send(can.Message(arbitration_id=0x1, is_error_frame=True))
    peer.send(can.Message(arbitration_id=0x466, data=b"\x01", is_extended_id=True))
    peer.send(can.Message(arbitration_id=0x003, data=b"\x30", is_extended_id=False))  # a request
    peer.send(to_message(reply))
    assert bus.recv(0.05) == reply  # the error, extended and non-group frames were dropped
    start = time.monotonic()
    assert bus.recv(0.01) is None  # then nothing within the timeout
    assert time.monotonic() - start < 0.5
    bus.send(CanFrame(0x404, bytes([48])))
    got = peer.recv(0.05)
    assert got is not None and got.arbitration_id == 0x404 and bytes(got.data) == bytes([48])


class RefusingBus(can.BusABC):
    def __init__(self) -> None:
        super().__init__(channel="can9")

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        raise can.CanOperationError("Transmit buffer full")

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        raise can.CanOperationError("Network is down")


def test_bus_errors_become_can_bus_errors_naming_the_bus() -> None:
    bus = PythonCanBus(RefusingBus(), "socketcan can9")
    with pytest.raises(CanBusError, match="socketcan can9: send of id 0x003 failed: Transmit"):
        bus.send(CanFrame(0x3, b"\x05"))
    with pytest.raises(CanBusError, match="socketcan can9: receive failed: Network is down"):
        bus.recv(0.01)
    bus.close()


# ----------------------------------------------------------------- config


@pytest.mark.parametrize(
    ("config", "names"),
    [
        ({"can_backend": "pcann"}, ["can_backend='pcann'", "'pcan'", "'socketcan'"]),
        ({"can_backend": "pcan", "can_interface": "PCAN USB"}, ["'PCAN USB'", "'pcan'"]),
        ({"can_bus": "emulated"}, ["can_bus='emulated'", "'adapter'", "'emulator'"]),
        ({"can_bus_options": {"a": 1}}, ["can_bus_options=", "can_bus='emulator'"]),
        ({"can_bus": "emulator", "can_bus_options": 3}, ["can_bus_options=3"]),
        ({"bus": "emulator"}, ["bus='emulator' is not a CanBus", "can_bus='emulator'"]),
    ],
)
def test_bad_bus_config_names_field_value_and_what_is_allowed(
    config: dict[str, object], names: list[str]
) -> None:
    with pytest.raises(ConfigurationError) as e:
        BarrettDriver(**config)
    for part in names:
        assert part in str(e.value)


def test_backend_and_channel_from_config_or_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    d = BarrettDriver(can_backend="pcan", can_interface="PCAN_USBBUS1")
    assert (d.config.can_backend, d.config.can_interface) == ("pcan", "PCAN_USBBUS1")
    monkeypatch.setenv("GRASP_HAL_CAN_BACKEND", "virtual")
    monkeypatch.setenv("GRASP_HAL_CAN_INTERFACE", "bench bus")  # any name, for virtual
    with pytest.raises(ConfigurationError, match="'bench bus'"):
        BarrettDriver()
    monkeypatch.setenv("GRASP_HAL_CAN_INTERFACE", "bench")
    assert BarrettDriver().config.can_backend == "virtual"


def test_the_driver_never_imports_the_emulator_or_mujoco() -> None:
    """The emulator is named in BUS_PROVIDERS, imported only when asked for."""
    import subprocess
    import sys

    code = (
        "import sys, drivers.barrett.driver, drivers.barrett.can_bus; "
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('sim_driver', 'mujoco')); "
        "print(bad); sys.exit(bool(bad))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stdout + out.stderr
