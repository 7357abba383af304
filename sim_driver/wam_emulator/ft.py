"""The wrist F/T puck's readings from the sim, in its wire units (raw int16 counts)."""

from __future__ import annotations

import numpy as np

from grasp_hal.sim_driver.driver import SimDriver
from grasp_hal.sim_driver.wam_emulator import units

_GRAVITY = np.array([0.0, 0.0, 9.81])


def ft_reading(sim: SimDriver, offset: list[int]) -> tuple[list[int], list[int], int | None]:
    """(force, torque) raw counts less the tare `offset`, and the status byte (None unless saturated)."""
    ft = sim.sensed.ft
    force, torque = units.ft_raw(ft[:3], ft[3:])
    raw, saturated = units.saturate16([v - o for v, o in zip(force + torque, offset, strict=True)])
    # a status byte only when a gauge saturated (robot-facts: "an extra status byte")
    return raw[:3], raw[3:], (1 if saturated else None)


def tare_offset(sim: SimDriver) -> list[int]:
    """The raw counts a tare subtracts: the last readings' mean, as the sim driver's own tare."""
    mean = np.mean(list(sim.ft.history) or [sim.sensed.ft], axis=0)
    force, torque = units.ft_raw(mean[:3], mean[3:])
    return force + torque


def accel_reading(sim: SimDriver) -> list[int]:
    """The accelerometer at rest [raw counts]: gravity's reaction in the sensor's frame (motion ignored)."""
    m, d = sim.model, sim.data
    site = int(m.sensor_objid[m.sensor("ft/force").id])
    a = d.site_xmat[site].reshape(3, 3).T @ _GRAVITY
    raw, _ = units.saturate16([round(v) for v in (a * units.FT_ACCEL_SCALE).tolist()])
    return raw
