"""The Barrett driver on the emulated WAM has the emulated world's trials; on a real bus it has none."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from grasp_hal.drivers.barrett.driver import BarrettDriver
from grasp_hal.drivers.barrett.emulated import EmulatedBarrettDriver, create_barrett_driver
from grasp_hal.hal.arm import WAM7_KD, WAM7_KP, ArmCommand
from grasp_hal.hal.driver import Lifecycle, create_driver
from grasp_hal.hal.simulation import Diagnostics, SensorFaults, SimulatedTrials, VideoRecording
from grasp_hal.sim_driver.driver import READY_Q, SimDriver
from grasp_hal.sim_driver.wam_emulator.pucks import SafetyMode


@pytest.fixture
def driver() -> Iterator[EmulatedBarrettDriver]:
    d = create_driver("barrett", can_bus="emulator", can_bus_options={"attendant": True})
    assert isinstance(d, EmulatedBarrettDriver)
    d.configure()
    yield d
    d.shutdown()


def test_only_the_emulated_bus_brings_trials() -> None:
    real = create_barrett_driver(can_backend="virtual", can_interface="nobody")
    assert type(real) is BarrettDriver  # the real-bus driver gains nothing
    for capability in (SimulatedTrials, SensorFaults, VideoRecording):
        assert not isinstance(real, capability)
    # the emulated one has the trials only: its world's faults and video are not offered
    assert not issubclass(EmulatedBarrettDriver, (SensorFaults, VideoRecording))
    assert not hasattr(BarrettDriver, "reset_trial") and not hasattr(BarrettDriver, "perceive")
    assert isinstance(real, Diagnostics)  # its bus counters are no sim behaviour
    assert isinstance(create_barrett_driver(can_bus="emulator"), SimulatedTrials)
    sim = SimDriver()
    assert all(isinstance(sim, c) for c in (SimulatedTrials, SensorFaults, VideoRecording))


def _pd_run(d: EmulatedBarrettDriver, cycles: int) -> list[np.ndarray]:
    """Hold READY with a PD (no gravity model: the arm sags a little, the same every time)."""
    out = []
    for _ in range(cycles):
        s = d.arm.read_state()
        d.arm.command_torque(ArmCommand(tau=np.clip(WAM7_KP * (READY_Q - s.q) - WAM7_KD * s.dq, -20, 20)))
        d.cycle()
        out.append(d.read().arm.q)
    return out


def test_a_trial_resets_the_world_and_the_devices_and_repeats_to_the_last_digit(
    driver: EmulatedBarrettDriver,
) -> None:
    d = driver
    world = d.bus.raw.world  # type: ignore[union-attr]
    runs, trials = [], []
    for _ in range(2):
        trial = d.reset_trial(object="maglite", seed=7)
        assert d.lifecycle is Lifecycle.INACTIVE and world.safety.mode is SafetyMode.IDLE
        assert d.time() == 0.0  # the trial's clock starts at 0, as the sim's does
        np.testing.assert_allclose(d.read().arm.q, READY_Q, atol=1e-3)
        pos, _ = d.object_pose()
        assert np.allclose(pos, trial["true"]["pos"])
        d.activate()
        runs.append(_pd_run(d, 200))
        trials.append(trial)
        # the attendant activated the WAM at the first torques: the PD moved the arm
        assert world.safety.mode is SafetyMode.ACTIVE
        assert d.perceive()["look"] == 1
    assert trials[0] == trials[1]
    assert world.activations == 2
    np.testing.assert_array_equal(np.array(runs[0]), np.array(runs[1]))
    assert np.max(np.abs(runs[0][-1] - READY_Q)) > 1e-4  # it did move (sagged under the PD)


def test_a_refused_trial_changes_nothing(driver: EmulatedBarrettDriver) -> None:
    d = driver
    d.reset_trial(object="maglite", seed=1)
    d.activate()
    _pd_run(d, 20)
    before = d.object_pose()[0].copy()
    with pytest.raises(ValueError, match="position"):
        d.reset_trial(object="maglite", position=(5.0, 0.0))
    with pytest.raises(ValueError, match="perception_error"):
        d.reset_trial(object="maglite", perception_error={"position_m": [0.1, 0.0]})
    assert d.lifecycle is Lifecycle.ACTIVE and not d.fault
    np.testing.assert_array_equal(d.object_pose()[0], before)
    _pd_run(d, 20)  # and it cycles on
    assert d.diagnostics()["bad_frames"] == 0
