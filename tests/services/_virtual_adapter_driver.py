"""A driver process whose CAN "adapter" is python-can's virtual bus with the emulated WAM on it.

``python _virtual_adapter_driver.py CHANNEL --json CONFIG``: starts a `WamEmulator`
on virtual channel CHANNEL in this process, then the driver node with CONFIG,
whose Barrett driver opens the same channel as an adapter (``can_backend``
``virtual``): the real-bus driver, as it runs on the arm, with something on
its bus to answer it (python-can's virtual bus reaches only its own process).
"""

from __future__ import annotations

import sys

from grasp_hal.services.driver_node import entry
from grasp_hal.sim_driver.wam_emulator import WamEmulator

if __name__ == "__main__":
    emulator = WamEmulator(sys.argv[1]).start()
    try:
        sys.exit(entry(sys.argv[2:]))
    finally:
        emulator.stop()
