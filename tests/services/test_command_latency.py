"""The simulated command latency (`services.latency`, `DriverCore`): a command acts
exactly the modelled number of periods after the state it answers, late draws come
from the trial's seed, bad settings are refused with the field named, and the
controller's operational-space loop stays stable at twice the default latency."""

from __future__ import annotations

import numpy as np
import pytest

from grasp_hal.control.engine import Engine
from grasp_hal.hal.arm import ArmCommand
from grasp_hal.hal.driver import create_driver
from grasp_hal.hal.hand import HandCommand, HandMode
from grasp_hal.hal.messages import CommandMsg, Mode
from grasp_hal.runtime.core_config import CoreConfig
from grasp_hal.runtime.driver_core import DriverCore
from grasp_hal.runtime.latency import DEFAULT_COMMAND_LATENCY, CommandDelays, latency_ticks
from grasp_hal.services.loopback import Loopback
from grasp_hal.sim_driver.driver import SimDriver


def _core(latency: float, jitter: float = 0.0) -> DriverCore:
    d = create_driver("sim")
    d.configure()
    return DriverCore(d, CoreConfig(clock="lockstep", command_latency=latency, latency_jitter=jitter))


def _cmd(seq: int, tau1: float) -> CommandMsg:
    hand = HandCommand(mode=(HandMode.POSITION,) * 4, value=np.array([0.7, 0.7, 0.7, 1.047]))
    return CommandMsg(seq=seq, arm=ArmCommand(tau=np.array([0.0, tau1, 0, 0, 0, 0, 0])), hand=hand)


@pytest.mark.parametrize("periods", [0, 1, 2, 3])
def test_a_command_acts_the_modelled_periods_after_its_state(periods):
    core = _core(periods * 0.002)
    try:
        core.arm()
        s = core.tick(None, 0.0)
        applied = {}
        for _ in range(12):  # each state's command is sent at once; the core holds it until due
            s = core.tick(_cmd(s.seq, float(s.seq)), 0.0)
            applied[s.seq] = core.cmd_seq  # the command that drove the period ending at s.seq
        assert s.mode == Mode.ACTIVE
        for seq, cmd_seq in applied.items():
            if seq - 1 - periods >= core.arm_seq:
                assert cmd_seq == seq - 1 - periods, (seq, cmd_seq)
    finally:
        core.driver.shutdown()


def test_late_commands_are_drawn_from_the_trials_seed():
    """One draw per period of simulated time: the same seed, the same late commands, however
    many (frozen) states came before."""
    a, b, c = CommandDelays(1, 0.1), CommandDelays(1, 0.1), CommandDelays(1, 0.1)
    for d, seed, first_seq in ((a, 7, 100), (b, 7, 3000), (c, 8, 100)):
        d.reseed(seed)
        for i in range(200):  # period i's state has seq first_seq + i
            d.stamp(first_seq + i, i)
    da = [a.delay(100 + i) for i in range(200)]
    assert da == [b.delay(3000 + i) for i in range(200)]  # the same trial, the same lateness
    assert da != [c.delay(100 + i) for i in range(200)]
    assert set(da) == {1, 2}
    big = CommandDelays(1, 0.1)
    big.reseed(3)
    late = []
    for i in range(5000):
        big.stamp(i, i)
        late.append(big.delay(i) == 2)
    assert 0.08 < np.mean(late) < 0.12
    # the period after state n applies the newest command that is due, never a later one
    for n in range(10, 5000):
        need = big.needed(n)
        assert big.due(need, n) and not big.due(need + 1, n)


def test_latency_rounds_up_to_whole_periods_and_bad_settings_are_refused():
    assert latency_ticks(0.0, 0.002) == 0
    assert latency_ticks(0.002, 0.002) == 1
    assert latency_ticks(0.0021, 0.002) == 2
    assert latency_ticks(DEFAULT_COMMAND_LATENCY, 0.002) == 1
    with pytest.raises(ValueError, match="command_latency"):
        CoreConfig(command_latency=-0.001)
    with pytest.raises(ValueError, match="command_latency.*watchdog"):
        CoreConfig(command_latency=0.009, watchdog=0.010)
    with pytest.raises(ValueError, match="latency_jitter"):
        CoreConfig(latency_jitter=1.0)


def test_the_real_robots_driver_takes_no_modelled_latency():
    from grasp_hal.hal.errors import ConfigurationError
    from grasp_hal.runtime.core_config import CoreSettings
    from grasp_hal.services.driver_config import DriverNodeConfig, DriverSettings, resolve_latency

    def node(name: str = "sim", **core: float) -> DriverNodeConfig:
        return DriverNodeConfig(driver=DriverSettings(name=name, core=CoreSettings(**core)))

    class Real:  # a driver that runs no trials: hardware
        pass

    assert resolve_latency(node("barrett"), Real()) == 0.0  # type: ignore[arg-type]
    with pytest.raises(ConfigurationError, match="latency is real"):
        resolve_latency(node("barrett", command_latency=0.002), Real())  # type: ignore[arg-type]
    d = SimDriver()
    assert resolve_latency(node(), d) == DEFAULT_COMMAND_LATENCY
    assert resolve_latency(node(command_latency=0.0), d) == 0.0


@pytest.mark.parametrize("jitter", [0.0, 0.1])
def test_a_cartesian_move_settles_at_twice_the_default_latency_in_process(jitter):
    """The engine's `move` (a Cartesian move through Eq. 1-2) and its posture hold with
    each command acting two periods (and sometimes three) after its state: every joint,
    J7 included, settles without oscillating."""
    drv = SimDriver()
    lb = Loopback(drv, Engine(), CoreConfig(clock="lockstep", command_latency=2 * DEFAULT_COMMAND_LATENCY,
                                            latency_jitter=jitter))
    lb.reset(object="hammer", seed=4)
    q0 = np.array(lb.state().robot.arm.q)
    reply = lb.run("move", {"params": {"pos": [0.55, 0.05, 0.05], "speed": 0.2}})
    assert reply["success"], reply
    qs, dqs = [], []
    for _ in range(500):  # 1 s of holding after the move
        lb.tick()
        r = lb.state().robot
        qs.append(np.array(r.arm.q))
        dqs.append(np.array(r.arm.dq))
    qs, dqs = np.array(qs), np.array(dqs)
    moved = np.abs(qs[-1] - q0)
    assert moved.max() > 0.05  # it did move
    # settled: the last half second holds within 2 mrad, and no joint is still swinging
    assert np.abs(qs[250:] - qs[-1]).max() < 2e-3
    assert np.abs(dqs[250:]).max() < 0.02, np.abs(dqs[250:]).max(axis=0)
    assert lb.core.mode == Mode.ACTIVE and lb.core.count.max_age <= 3
