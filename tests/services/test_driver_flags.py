"""--driver and --bus on the command line: the driver config they make, and what they refuse."""

from __future__ import annotations

import pytest

from grasp_hal.services.configs import ConfigError, driver_config_of


def test_bus_emulator_puts_the_attendant_and_the_object_into_the_emulators_options() -> None:
    cfg = driver_config_of("barrett", "emulator", {"can_bus_options": {"noise_every": 5}}, "hammer")
    assert cfg == {"can_bus": "emulator",
                   "can_bus_options": {"attendant": True, "noise_every": 5, "sim": {"object": "hammer"}}}
    # a config that says otherwise wins over the default, never silently over the flag
    assert driver_config_of("barrett", "emulator", {"can_bus_options": {"attendant": False}})[
        "can_bus_options"]["attendant"] is False
    assert driver_config_of("sim", None, None, "pipe") == {"object": "pipe"}
    assert driver_config_of("barrett", None, {"can_interface": "can1"}) == {"can_interface": "can1"}


@pytest.mark.parametrize(("driver", "bus", "config", "obj", "match"), [
    ("sim", "emulator", None, None, "only the barrett driver has a bus"),
    ("barrett", None, None, "hammer", "--object: for a simulated scene only"),
    ("barrett", "adapter", None, "hammer", "--object: for a simulated scene only"),
    ("barrett", "emulator", {"can_bus": "adapter"}, None, "can_bus='adapter'"),
    ("barrett", "adapter", {"can_bus": "emulator"}, None, "can_bus='emulator'"),
    ("barrett", "emulator", {"can_bus_options": [1]}, None, "can_bus_options: expected a map"),
])
def test_contradictions_are_refused_naming_the_flag(driver, bus, config, obj, match) -> None:
    with pytest.raises(ConfigError, match=match):
        driver_config_of(driver, bus, config, obj)
