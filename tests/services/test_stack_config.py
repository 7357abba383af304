"""The stack's config file (`grasp-hal launch --stack-config`): its sections parsed and checked
with messages that name the dotted field and what is allowed, the flags over the file, a bad
file refused with exit code 2 before anything starts, and the limits reaching the driver."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from _service_stack import ROOT, launch

from grasp_hal.cli import parser
from grasp_hal.services.commands.launch import stack_config
from grasp_hal.services.configs import ConfigError, from_dict, to_dict, to_json
from grasp_hal.services.driver_config import DriverNodeConfig
from grasp_hal.services.supervisor_config import SupervisorConfig

STACK = {
    "robot": "wam2",
    "child_mode": "client",
    "driver": {
        "name": "sim",
        "config": {"object": "hammer"},
        "core": {"clock": "lockstep", "watchdog": 0.02, "command_latency": 0.004, "latency_jitter": 0.1,
                 "controller_rate": 250, "hold_servo": False},
        "limits": {"force_limit": 50, "position_tolerance": 0.03, "outward_speed": 0.04,
                   "strain_range": [1100, 2700], "max_damping": [50, 50, 25, 25, 5, 5, 1],
                   "max_stiffness": [450, 900, 300, 225, 30, 30, 6], "joints": {"velocity": [2.0] * 7}},
    },
    "controller": {"primitives": "grasp_hal.control.primitives:PRIMITIVES"},
    "recorder": {"path": "run.mcap"},
}


def _write(tmp_path: Path, data: dict, name: str = "stack.json") -> str:
    path = tmp_path / name
    path.write_text(json.dumps(data), encoding="utf-8")
    return str(path)


def _config(*argv: str, log: str | None = None) -> SupervisorConfig:
    args = parser().parse_args([*(["--log", log] if log else []), "launch", *argv])
    args.log_given, args.log = log is not None, log or "INFO"
    return stack_config(args)


def test_a_file_sets_every_section_and_the_driver_process_gets_its_core_and_limits(tmp_path):
    c = _config("--stack-config", _write(tmp_path, STACK))
    assert c.robot == "wam2" and c.child_mode == "client" and c.recorder.path == "run.mcap"
    core, limits = c.driver.core, c.driver.limits
    assert core.clock == "lockstep" and core.watchdog == 0.02 and core.hold_servo is False
    assert core.controller_rate == 250 and core.command_latency == 0.004 and core.latency_jitter == 0.1
    assert limits.force_limit == 50 and limits.strain_range == (1100, 2700)
    assert limits.max_damping.tolist() == [50, 50, 25, 25, 5, 5, 1] and limits.joints.velocity.tolist() == [2.0] * 7
    assert c.controller_node().clock == "lockstep"
    # the driver's child config, through its JSON argument, is the same
    node = from_dict(DriverNodeConfig, json.loads(to_json(c.driver_node())), "driver")
    assert node.driver.limits.as_dict() == limits.as_dict() and node.driver.core == core
    cc = node.driver.core.core_config(0.002, node.driver.limits, 0.004, 0.1)
    assert cc.watchdog == 0.02 and cc.state_every == 2 and cc.hold_servo is False and cc.limits.force_limit == 50


def test_toml_reads_as_json(tmp_path):
    toml = tmp_path / "stack.toml"
    toml.write_text('robot = "wam4"\n[driver.core]\nwatchdog = 0.015\n[driver.limits]\nforce_limit = 60.0\n',
                    encoding="utf-8")
    c = _config("--stack-config", str(toml))
    assert c.robot == "wam4" and c.driver.core.watchdog == 0.015 and c.driver.limits.force_limit == 60.0


def test_the_defaults_are_the_flags_defaults():
    c = _config()
    assert to_dict(c) == to_dict(SupervisorConfig(log_level="INFO"))
    assert c.robot == "wam0" and c.driver.name == "sim" and c.driver.core.clock == "realtime"
    assert c.driver.core.watchdog is None and c.driver.core.latency_jitter == 0.0 and c.child_mode == "peer"
    assert c.driver.core.core_config(0.002, c.driver.limits, 0.002, 0.0).watchdog == pytest.approx(0.010)
    slow = _config("--controller-rate", "100").driver.core
    assert slow.core_config(0.002, c.driver.limits, 0.002, 0.0).watchdog == pytest.approx(0.018)


def test_a_flag_given_overrides_the_file_and_a_flag_not_given_leaves_it(tmp_path):
    path = _write(tmp_path, {**STACK, "log_level": "DEBUG"})
    kept = _config("--stack-config", path)
    assert kept.log_level == "DEBUG" and kept.driver.core.latency_jitter == 0.1
    c = _config("--stack-config", path, "--watchdog", "0.03", "--clock", "realtime", "--latency-jitter", "0",
                "--robot", "wam5", "--object", "pipe", "--driver-config", '{"seed": 3}', "--record", "other.mcap",
                "--child-mode", "peer", "--primitives", "m:P", log="WARNING")
    assert c.driver.core.watchdog == 0.03 and c.driver.core.clock == "realtime" and c.driver.core.latency_jitter == 0
    assert c.driver.core.controller_rate == 250 and c.driver.limits.force_limit == 50  # the file's, not flagged
    assert c.robot == "wam5" and c.child_mode == "peer" and c.recorder.path == "other.mcap"
    assert c.driver.config == {"object": "pipe", "seed": 3} and c.controller.primitives == "m:P"
    assert c.log_level == "WARNING"


@pytest.mark.parametrize(("data", "message"), [
    ({"driver": {"core": {"watchdog": 5}}}, r"^driver\.core\.watchdog: expected seconds in \[0\.002, 1\].*got 5$"),
    ({"driver": {"limits": {"force_limit": 0}}}, r"^driver\.limits\.force_limit: expected newtons in \[1, 10000\]"),
    ({"driver": {"limits": {"max_stiffness": [1e4] * 7}}},
     r"^driver\.limits\.max_stiffness: expected 7 gains \[N m/rad\] each in \[0, \[900, 1800"),
    ({"driver": {"limits": {"strain_range": [3000, 2000]}}}, r"^driver\.limits\.strain_range: expected whole counts"),
    ({"driver": {"limits": {"joints": {"velocity": [3.0] * 7}}}}, r"^driver\.limits\.joints: expected the WAM's"),
    ({"driver": {"core": {"controller_rate": 300}}}, r"^driver\.core\.controller_rate: 300 Hz, expected the driver's"),
    ({"driver": {"core": {"watchdog": 0.004}}}, r"^driver\.core\.command_latency: 0\.002 s, expected at most 0 s"),
    ({"driver": {"core": {"clock": "fast"}}}, r"^driver\.core\.clock: 'fast' is not one of \['realtime', 'lockstep'\]"),
    ({"driver": {"core": {"hold_servo": "no"}}}, r"^driver\.core\.hold_servo: expected true or false"),
    ({"driver": {"core": {"watchdog_ms": 10}}}, r"^driver\.core: unknown field\(s\) \['watchdog_ms'\]; allowed: "),
    ({"driver": {"limits": []}}, r"^driver\.limits: expected a map, got \[\]$"),
    ({"controller": {"primitives": "nope"}}, r"^controller\.primitives: expected 'module:ATTRIBUTE'"),
    ({"start_timeout_s": 0}, r"^start_timeout_s: expected seconds in \[0\.1, 3600\]"),
])
def test_a_wrong_value_is_named_by_its_dotted_field_with_what_is_allowed(tmp_path, data, message):
    with pytest.raises(ConfigError, match=message):
        _config("--stack-config", _write(tmp_path, data))


def test_a_bad_flag_is_named_by_its_field_too():
    with pytest.raises(ConfigError, match=r"^driver\.core\.watchdog: expected seconds in \[0\.002, 1\]"):
        _config("--watchdog", "10")


def _cli(*argv: str) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))
    return subprocess.run([sys.executable, "-m", "grasp_hal", "launch", "--listen", "tcp/127.0.0.1:1", *argv],
                          capture_output=True, text=True, env=env, cwd=ROOT, timeout=60)


def test_launch_refuses_a_bad_file_with_exit_code_2_before_starting_anything(tmp_path):
    out = tmp_path / "never.mcap"
    bad = _write(tmp_path, {"driver": {"core": {"watchdog": 5}}, "recorder": {"path": str(out)}})
    r = _cli("--stack-config", bad)
    assert r.returncode == 2 and '"ready"' not in r.stdout
    assert "grasp-hal launch: driver.core.watchdog: expected seconds in [0.002, 1]" in r.stderr, r.stderr
    assert not out.exists()  # no recorder either
    r = _cli("--stack-config", str(tmp_path / "missing.json"))
    assert r.returncode == 2 and "--stack-config" in r.stderr
    broken = tmp_path / "broken.json"
    broken.write_text("{", encoding="utf-8")
    r = _cli("--stack-config", str(broken))
    assert r.returncode == 2 and "not valid JSON" in r.stderr
    r = _cli("--watchdog-ms", "10")  # the flag is gone: seconds, --watchdog S
    assert r.returncode == 2 and "--watchdog-ms" in r.stderr


def test_a_launch_with_a_file_runs_the_driver_with_its_limits_and_core(tmp_path):
    data = {"driver": {"config": {"object": "hammer"},
                       "core": {"clock": "lockstep", "watchdog": 0.02, "hold_servo": False},
                       "limits": {"force_limit": 50, "outward_speed": 0.04}}}
    s = launch(tmp_path, "--stack-config", _write(tmp_path, data), "--watchdog", "0.016")
    try:
        st = s.client().driver_status()
        assert st["limits"]["force_limit"] == 50 and st["limits"]["outward_speed"] == 0.04
        assert st["limits"]["position_tolerance"] == 0.05  # the default
        assert st["watchdog"] == pytest.approx(0.016) and st["hold_servo"] is False  # the flag over the file
        assert st["clock"] == "lockstep"
    finally:
        s.stop()


def test_the_readmes_example_file_is_a_valid_stack_config(tmp_path):
    text = (ROOT / "services" / "README.md").read_text(encoding="utf-8")
    example = text.split("## The stack's config file", 1)[1].split("```json", 1)[1].split("```", 1)[0]
    c = _config("--stack-config", _write(tmp_path, json.loads(example)))
    assert c.driver.limits.force_limit == 50 and c.driver.core.watchdog == 0.012 and c.recorder.path == "run.mcap"
