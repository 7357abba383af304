"""The four HAL devices of the simulated robot, over one `SimDriver`'s MuJoCo data."""

from __future__ import annotations

from collections import deque
from typing import TYPE_CHECKING

import numpy as np

from grasp_hal.hal.arm import Arm, ArmCommand, ArmState, JointLimits
from grasp_hal.hal.force_torque import ForceTorqueSensor, Wrench
from grasp_hal.hal.hand import BH280_GEOMETRY, BH280_RANGES, Hand, HandCommand, HandState
from grasp_hal.hal.strain import StrainGauges, StrainReading

if TYPE_CHECKING:
    from grasp_hal.sim_driver.driver import SimDriver


class SimArm(Arm):
    def __init__(self, driver: SimDriver, limits: JointLimits) -> None:
        self._d = driver
        self.limits = limits
        self.tau_cmd = np.zeros(7)
        self._neg_lim: tuple[np.ndarray, np.ndarray] | None = None

    def read_state(self) -> ArmState:
        s = self._d.sensed
        return ArmState(q=s.q, dq=s.dq, tau=s.tau)

    def command_torque(self, command: ArmCommand) -> ArmCommand:
        self._d.require_active("arm")
        # np.clip's result for finite values (ArmCommand's are), by two cheaper ufuncs
        lim = self.limits.torque
        neg = self._neg_lim
        if neg is None or neg[0] is not lim:
            neg = self._neg_lim = (lim, -lim)  # the limits are frozen: negated once
        tau = np.minimum(np.maximum(command.tau, neg[1]), lim)
        if tau.tolist() != command.tau.tolist():
            self._d.clamped += 1
        tau.setflags(write=False)
        self.tau_cmd = tau
        return ArmCommand.trusted(tau)  # finite (command.tau is), clamped, new


class SimHand(Hand):
    def __init__(self, driver: SimDriver) -> None:
        self._d = driver
        self.geometry = BH280_GEOMETRY
        self.ranges = BH280_RANGES

    def read_state(self) -> HandState:
        s = self._d.sensed
        return HandState(
            inner=s.inner,
            outer=s.outer,
            spread=s.spread,
            status=self._d.hand_model.status(),  # type: ignore[arg-type]
            breakaway=tuple(self._d.hand_model.breakaway),  # type: ignore[arg-type]
        )

    def command(self, command: HandCommand) -> HandCommand:
        self._d.require_active("hand")
        self._d.hand_model.command(command)
        m = self._d.hand_model.motors
        return HandCommand(
            mode=tuple(x.mode for x in m),  # type: ignore[arg-type]
            value=np.array([x.goal if x.mode == 1 else x.value for x in m]),
            max_velocity=np.array([x.vmax for x in m]),
            max_torque=np.array([x.tmax for x in m]),
        )


class SimForceTorque(ForceTorqueSensor):
    """Readings quantised like the real puck's wire format (1/256 N, 1/4096 N m)."""

    def __init__(self, driver: SimDriver) -> None:
        self._d = driver
        self.offset = np.zeros(6)
        self.history: deque[np.ndarray] = deque(maxlen=25)

    def raw(self) -> np.ndarray:
        return self._d.sensed.ft

    def read(self) -> Wrench:
        w = self.raw() - self.offset
        return Wrench(force=w[:3], torque=w[3:])

    def tare(self) -> None:
        # the mean of the last 50 ms, as a real tare averages out the noise
        self.offset = np.mean(self.history, axis=0) if self.history else self.raw().copy()


class SimStrain(StrainGauges):
    def __init__(self, driver: SimDriver) -> None:
        self._d = driver

    def read(self) -> StrainReading:
        return StrainReading(raw=tuple(map(int, self._d.sensed.strain.tolist())))  # type: ignore[arg-type]
