"""The simulated sensors' model: the values sensed after each step (`Sensed`), the
strain gauges' and the wrist F/T's gains, noise, quantisation and injected faults."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from grasp_hal.hal.strain import RAW_MAX, RAW_MIN, RAW_UNLOADED

#: Strain gauge scale: the rated +-1 N m over the 12-bit range; each finger's
#: gauge differs a little, as real ones do (calibration is per finger).
STRAIN_COUNTS_PER_NM = (1900.0, 1750.0, 2050.0)
STRAIN_NONLINEARITY = 0.08  # relative gain change per N m
#: The F/T puck's signed 16-bit range: force in 1/256 N, torque in 1/4096 N m.
_FT_LO = np.array([-128.0] * 3 + [-8.0] * 3)
_FT_HI = np.array([127.996] * 3 + [7.9998] * 3)


def _frozen(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


_isfinite = math.isfinite


@dataclass
class Sensed:
    """The sensors' last reading (raw strain counts, F/T before the tare)."""

    q: np.ndarray = field(default_factory=lambda: np.zeros(7))
    dq: np.ndarray = field(default_factory=lambda: np.zeros(7))
    tau: np.ndarray = field(default_factory=lambda: np.zeros(7))
    inner: np.ndarray = field(default_factory=lambda: np.zeros(3))
    outer: np.ndarray = field(default_factory=lambda: np.zeros(3))
    spread: float = 0.0
    strain: np.ndarray = field(default_factory=lambda: np.full(3, RAW_UNLOADED))
    ft: np.ndarray = field(default_factory=lambda: np.zeros(6))


class SensorModel:
    """The sensing of `SimDriver` (a base of it, over the driver's MuJoCo views)."""

    def _init_sensors(self, strain_noise: float, ft_noise: tuple[float, float]) -> None:
        """The noise, gains and quanta of the sensors, and the first (unloaded) reading."""
        self.strain_noise = float(strain_noise)
        self.ft_noise = (float(ft_noise[0]), float(ft_noise[1]))
        self._noise_scale = np.array([self.strain_noise] * 3 + [self.ft_noise[0]] * 3 + [self.ft_noise[1]] * 3)
        self._strain_gain = np.array(STRAIN_COUNTS_PER_NM)
        self._ft_quantum = np.array([256.0] * 3 + [4096.0] * 3)
        self.sensed = Sensed()

    def _sense(self) -> None:
        """Read the sensors after a step. Every array stored in `sensed` is new and
        read-only (never changed afterwards), so the HAL values take it without a copy."""
        s = self.sensed
        qpos = self._qpos
        s.q = _frozen(qpos[self._arm_qsl].copy())
        s.dq = _frozen(self._qvel[self._arm_vsl].copy())
        s.tau = _frozen(self._actuator_force[self._arm_asl].copy())
        s.inner = _frozen(qpos[self._inner_q])  # fancy indexing copies
        s.outer = _frozen(qpos[self._distal_q])
        s.spread = float(qpos[self._spread_q0])
        sd = self._sensordata
        # one draw for the three strain and the six F/T noises: the same numbers, in
        # the same order, as three scalar draws and two of three (numpy's normal(0, s)
        # is 0 + s * standard_normal(), the ziggurat draw)
        noise = self._noise_scale * self.rng.standard_normal(9)
        noise += 0.0
        ft = sd[self._ft_sl] + noise[3:]  # a new array (the sum)
        # strain: torque through each distal joint, on the joint's axis (-y of the
        # site). The gauge is mounted so that a fingertip pressed onto a surface
        # (the load that closes the distal link against its servo) reads higher, as
        # in the paper's Fig. 9; a grasp contact on the pad (pushing it open) reads lower.
        faults = self.faults
        tau_l = sd.tolist()
        tau_l = [tau_l[i] for i in self._strain_il]
        if not faults and all(map(_isfinite, tau_l)):
            # the usual case on plain floats: numpy's elementwise operations below one by
            # one, in its order; round() is np.rint for a finite number (half to even),
            # and the counts are clipped as np.clip clips them
            n_l = noise.tolist()
            counts = [min(max(round(RAW_UNLOADED + (g * (1 + STRAIN_NONLINEARITY * abs(t))) * t + n), RAW_MIN),
                          RAW_MAX) for g, t, n in zip(self._strain_gain_l, tau_l, n_l, strict=False)]
            s.strain = _frozen(np.array(counts, dtype=np.float64))
            self._finish_ft(ft)
            return
        tau = sd[self._strain_idx]
        gain = self._strain_gain * (1 + STRAIN_NONLINEARITY * np.abs(tau))
        strain = RAW_UNLOADED + gain * tau + noise[:3]
        self._quantize_ft(ft)
        self._apply_sensor_faults(strain, ft)
        # np.clip's counts (the clip bounds are integers; a -0.0 would read 0 either way)
        np.rint(strain, out=strain)
        s.strain = _frozen(np.minimum(np.maximum(strain, RAW_MIN, out=strain), RAW_MAX, out=strain))
        s.ft = _frozen(ft)
        self.ft.history.append(ft)

    def _quantize_ft(self, ft: np.ndarray) -> None:
        """The puck's wire format, in place: 1/256 N and 1/4096 N m, signed 16 bit
        (np.round is np.rint)."""
        q = self._ft_quantum
        ft *= q
        np.rint(ft, out=ft)
        ft /= q
        np.minimum(np.maximum(ft, _FT_LO, out=ft), _FT_HI, out=ft)

    def _finish_ft(self, ft: np.ndarray) -> None:
        """The F/T reading quantised and stored (no sensor fault injected)."""
        self._quantize_ft(ft)
        self.sensed.ft = _frozen(ft)
        self.ft.history.append(ft)

    def _apply_sensor_faults(self, strain: np.ndarray, ft: np.ndarray) -> None:
        f = self.faults
        if not f:
            return
        if "strain_saturated" in f:
            strain[f["strain_saturated"]] = RAW_MAX
        if "strain_frozen" in f:
            strain[:] = self.sensed.strain
        if "ft_frozen" in f:
            ft[:] = self.sensed.ft
        if "ft_nan" in f:
            ft[:] = np.nan

    def inject_fault(self, name: str, value: Any = True) -> None:
        """Fault injection for reliability tests: strain_saturated (finger index),
        strain_frozen, ft_frozen, ft_nan, finger_stuck (finger index); None clears."""
        allowed = {"strain_saturated", "strain_frozen", "ft_frozen", "ft_nan", "finger_stuck"}
        if name not in allowed:
            raise ValueError(f"fault: unknown {name!r}; allowed: {sorted(allowed)}")
        if value is None:
            self.faults.pop(name, None)
        else:
            self.faults[name] = value
