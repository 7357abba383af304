"""Hand pucks 11-14 over the sim's `HandModel`: puck properties in, finger motion out.

A BH8-280 puck runs a move when its MODE is set (TRAPEZOIDAL to E at MV with
MT, VELOCITY at V, TORQUE at T, PID holds, IDLE lets go) or on a CMD (HI homes,
OPEN, CLOSE). While a trapezoidal move runs the puck reports MODE
TRAPEZOIDAL; once it has reached its end or stalled it reports PID if HOLD is
set, else IDLE, as the firmware does. Encoders: the motor's, and the
breakaway (inner-link) encoder in a 6-byte reply for F1-F3.
"""

from __future__ import annotations

import numpy as np

from grasp_hal.drivers.barrett import protocol as pr
from grasp_hal.hal.hand import FingerStatus, HandCommand, HandMode
from grasp_hal.sim_driver.driver import SimDriver
from grasp_hal.sim_driver.wam_emulator import units
from grasp_hal.sim_driver.wam_emulator.pucks import MotorPuck

M = pr.MotorProp
_MOVES = (pr.MotorMode.TRAPEZOIDAL,)


class HandPucks:
    """The four hand pucks' motion state, acting on `sim`'s hand model.

    Args:
        sim: the configured simulation whose hand the pucks drive.
        pucks: the pucks 11-14 (their properties).
    """

    def __init__(self, sim: SimDriver, pucks: dict[int, MotorPuck]) -> None:
        self._sim = sim
        self._pucks = pucks
        #: Encoder offsets [counts] after a SET of P (a redefined position).
        self.offset = {n: 0 for n in pr.HAND_NODES}
        #: What each puck runs: its MODE, or TRAPEZOIDAL for a CMD move.
        self.running = {n: int(pr.MotorMode.IDLE) for n in pr.HAND_NODES}

    # -------------------------------------------------------- readings

    def positions(self, node: int) -> tuple[int, int | None]:
        """(motor, breakaway or None) encoder counts of hand puck `node`."""
        s = self._sim.sensed
        i = pr.HAND_NODES.index(node)
        if i == 3:
            return units.spread_counts(s.spread) + self.offset[node], None
        motor, inner = units.finger_counts(float(s.inner[i]), float(s.outer[i]))
        return motor + self.offset[node], inner

    def strain(self, node: int) -> int:
        """SG of puck `node`: the finger's raw 12-bit gauge; the spread has none (0)."""
        i = pr.HAND_NODES.index(node)
        return int(self._sim.sensed.strain[i]) if i < 3 else 0

    def mode(self, node: int) -> int:
        return self.running[node]

    # -------------------------------------------------------- commands

    def on_set(self, node: int, prop: int, value: int) -> None:
        """Act on a SET the puck has taken (its property store already holds it)."""
        i = pr.HAND_NODES.index(node)
        if prop == M.P:
            self.offset[node] += value - self.positions(node)[0]
        elif prop == M.MODE:
            self._start(i, node, value)
        elif prop == M.CMD:
            self._run_cmd(i, node, value)
        elif prop in (M.E, M.MV, M.MT, M.V, M.T) and self.running[node] != pr.MotorMode.IDLE:
            # a new goal, speed or limit of the running mode takes effect at once
            self._start(i, node, self.running[node])

    def after_step(self) -> None:
        """After a physics step: a finished move leaves TRAPEZOIDAL for PID or IDLE."""
        motors = self._sim.hand_model.motors
        for i, node in enumerate(pr.HAND_NODES):
            if self.running[node] not in _MOVES or motors[i].status is FingerStatus.MOVING:
                continue
            # the motor stops either way; the fingers' worm gears keep them where they are
            hold = self._pucks[node].props[M.HOLD]
            self.running[node] = int(pr.MotorMode.PID if hold else pr.MotorMode.IDLE)

    def reset(self) -> None:
        """The pucks dropped to IDLE (the safety module left ACTIVE)."""
        self.running = {n: int(pr.MotorMode.IDLE) for n in pr.HAND_NODES}

    # -------------------------------------------------------- internals

    def _start(self, i: int, node: int, mode: int) -> None:
        props, ipnm = self._pucks[node].props, self._pucks[node].ipnm
        tmax = units.hand_torque(props[M.MT], i, ipnm)
        if mode == pr.MotorMode.TRAPEZOIDAL:
            goal = units.hand_angle(props[M.E] - self.offset[node], i)
            vmax = units.hand_speed(props[M.MV], i)
            self._command(i, HandMode.POSITION, goal, vmax, tmax)
        elif mode == pr.MotorMode.VELOCITY:
            self._command(i, HandMode.VELOCITY, units.hand_speed(props[M.V], i), tmax=tmax)
        elif mode == pr.MotorMode.TORQUE:
            self._command(i, HandMode.TORQUE, units.hand_torque(props[M.T], i, ipnm), tmax=tmax)
        elif mode == pr.MotorMode.PID:
            self._command(i, HandMode.POSITION, self._motor_position(i), tmax=tmax)
        else:  # IDLE, or DUTY (not emulated): the motor lets go
            self._command(i, HandMode.IDLE, 0.0)
        self.running[node] = int(mode)

    def _run_cmd(self, i: int, node: int, cmd: int) -> None:
        r = self._sim.hand_model.ranges
        top = r.inner_command_max if i < 3 else r.spread[1]
        speed = r.finger_speed if i < 3 else r.spread_speed
        goal = top if cmd == pr.HAND_CMD_CLOSE else 0.0
        tmax = units.hand_torque(self._pucks[node].props[M.MT], i, self._pucks[node].ipnm)
        if cmd == pr.HAND_CMD_HI:
            self.offset[node] = 0  # homing finds the stop and zeroes the encoder there
        self._command(i, HandMode.POSITION, goal, speed, tmax)
        self.running[node] = int(pr.MotorMode.TRAPEZOIDAL)

    def _motor_position(self, i: int) -> float:
        s = self._sim.sensed
        if i == 3:
            return float(s.spread)
        return self._sim.hand_model.motor_position(i, float(s.inner[i]), float(s.outer[i]))

    def _command(
        self, i: int, mode: HandMode, value: float, vmax: float | None = None, tmax: float | None = None
    ) -> None:
        """Command motor `i` alone: the others get what they run now, so they go on."""
        motors = self._sim.hand_model.motors
        modes = [m.mode for m in motors]
        values = [m.goal if m.mode == HandMode.POSITION else m.value for m in motors]
        vmaxes = [m.vmax for m in motors]
        tmaxes = [m.tmax for m in motors]
        modes[i], values[i] = mode, value
        vmaxes[i] = vmaxes[i] if vmax is None else max(0.0, vmax)
        tmaxes[i] = tmaxes[i] if tmax is None else max(0.0, tmax)
        self._sim.hand_model.command(
            HandCommand(
                mode=tuple(modes),  # type: ignore[arg-type]
                value=np.array(values),
                max_velocity=np.array(vmaxes),
                max_torque=np.array(tmaxes),
            )
        )
