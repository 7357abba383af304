"""grasp-hal: a hardware-abstraction service for the Barrett WAM + BH8-280.

The import root of the project. Its layers are packages of their own folders,
mapped under this one by `pyproject.toml` (``package-dir``), lowest first:
`grasp_hal.hal` (the interfaces), `grasp_hal.robot_model`, `grasp_hal.drivers`
and `grasp_hal.sim_driver`, `grasp_hal.runtime` (the driver's loop, limits and
watchdog), `grasp_hal.control` (the primitives), `grasp_hal.services` (the
processes over Zenoh), `grasp_hal.evaluation` and `grasp_hal.cli`.
"""

from __future__ import annotations

from pathlib import Path

__version__ = "0.1.0"

# Run from a source checkout (the folders beside this one, not an installed copy),
# the layers' folders are found there: the same code whatever is installed.
_root = Path(__file__).resolve().parent.parent
if (_root / "pyproject.toml").is_file() and (_root / "hal" / "__init__.py").is_file():
    __path__.append(str(_root))  # noqa: F821 (a package's own search path)
