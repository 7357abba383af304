"""Keys, Zenoh settings and process configs: validated, with messages that name the field."""

from __future__ import annotations

import json

import pytest

from grasp_hal.runtime.core_config import CoreSettings
from grasp_hal.services.configs import ConfigError, from_dict, to_dict
from grasp_hal.services.driver_config import DriverNodeConfig, DriverSettings
from grasp_hal.services.keys import KeyExprError, Keys
from grasp_hal.services.supervisor_config import SupervisorConfig
from grasp_hal.services.zenoh_config import ZenohConfig, ZenohConfigError, local_endpoints


def test_keys_live_under_grasp_robot():
    k = Keys("wam3")
    assert k.state == "grasp/wam3/state"
    assert k.primitive("pick_and_place") == "grasp/wam3/primitive/pick_and_place"
    assert k.series("abc123") == "grasp/wam3/series/abc123"
    assert k.alive("driver") == "grasp/wam3/alive/driver"
    assert Keys().sim_reset == "grasp/wam0/sim/reset"
    for bad in ("wam/0", "*", "", "a b", "$x"):
        with pytest.raises(KeyExprError, match="robot"):
            Keys(bad)
    with pytest.raises(KeyExprError, match=r"unknown process 'robot'"):
        k.alive("robot")


def test_zenoh_config_turns_multicast_off_and_sets_the_endpoints():
    cfg = ZenohConfig(mode="peer", listen=("tcp/127.0.0.1:0",), connect=("tcp/127.0.0.1:7447",))
    z = cfg.build()
    assert json.loads(z.get_json("scouting/multicast/enabled")) is False
    assert json.loads(z.get_json("mode")) == "peer"
    assert json.loads(z.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7447"]
    assert json.loads(ZenohConfig(multicast=True).build().get_json("scouting/multicast/enabled"))
    with pytest.raises(ZenohConfigError, match=r"zenoh.mode: 'server' is not one of"):
        ZenohConfig(mode="server")
    with pytest.raises(ZenohConfigError, match=r"zenoh.connect: '7447' is not an endpoint"):
        ZenohConfig(connect=("7447",))
    assert local_endpoints(["tcp/0.0.0.0:7447", "tcp/[::]:1"]) == (
        "tcp/127.0.0.1:7447",
        "tcp/127.0.0.1:1",
    )


def test_process_configs_round_trip_and_name_bad_fields():
    sup = SupervisorConfig(listen=("tcp/127.0.0.1:9000",),
                           driver=DriverSettings(core=CoreSettings(clock="lockstep")))
    drv = sup.driver_node()
    assert drv.supervised and drv.zenoh.mode == "peer" and drv.driver.core.clock == "lockstep"
    assert drv.zenoh.connect == ("tcp/127.0.0.1:9000",)
    assert to_dict(from_dict(DriverNodeConfig, json.loads(json.dumps(to_dict(drv))), "driver")) == to_dict(drv)
    with pytest.raises(ConfigError, match=r"driver: unknown field\(s\) \['colour'\]"):
        from_dict(DriverNodeConfig, {"colour": "red"}, "driver")
    with pytest.raises(
        ConfigError, match=r"^driver.driver.core.clock: 'fast' is not one of \['realtime', 'lockstep'\]"
    ):
        from_dict(DriverNodeConfig, {"driver": {"core": {"clock": "fast"}}}, "driver")
    with pytest.raises(ConfigError, match=r"^driver.driver.core.watchdog: expected seconds in \[0.002, 1\]"):
        from_dict(DriverNodeConfig, {"driver": {"core": {"watchdog": 0}}}, "driver")
