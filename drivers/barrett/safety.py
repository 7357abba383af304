"""The WAM safety module (CAN node 10): its modes and who may change them.

libbarrett ``include/barrett/products/safety_module.h``: modes ESTOP, IDLE,
ACTIVE; "For safety reasons, the SafetyModule will ignore requests to move from
ESTOP to IDLE, or from IDLE to ACTIVE." Those moves are a person's, on the
pendant. Software may always E-stop and may go ACTIVE -> IDLE (in IDLE the
motor windings are shorted, so the arm settles slowly instead of falling).
"""

from __future__ import annotations

from enum import IntEnum

from grasp_hal.drivers.barrett.errors import SafetyInterlockError


class SafetyMode(IntEnum):
    """Safety module MODE values (``SafetyModule::SafetyMode``)."""

    ESTOP = 0
    IDLE = 1
    ACTIVE = 2


#: What a person does on the pendant to reach each mode.
PENDANT_ACTION = {
    SafetyMode.IDLE: "release the E-stop and press Shift+Idle on the pendant",
    SafetyMode.ACTIVE: "press Shift+Activate on the pendant",
}


def software_may_request(current: SafetyMode, requested: SafetyMode) -> bool:
    """Whether software may ask the safety module to go from `current` to `requested`."""
    if requested is current or requested is SafetyMode.ESTOP:
        return True
    return current is SafetyMode.ACTIVE and requested is SafetyMode.IDLE


def check_software_request(current: SafetyMode, requested: SafetyMode) -> None:
    """Raise unless software may make the move (the module would ignore it anyway).

    Raises:
        SafetyInterlockError: ESTOP -> IDLE/ACTIVE or IDLE -> ACTIVE; the message
            says what the person at the pendant has to do.
    """
    if software_may_request(current, requested):
        return
    action = PENDANT_ACTION[requested]
    if current is SafetyMode.ESTOP and requested is SafetyMode.ACTIVE:
        action = f"{PENDANT_ACTION[SafetyMode.IDLE]}, then {action}"
    raise SafetyInterlockError(
        f"barrett driver: software may not move the safety module (CAN node 10) "
        f"{current.name} -> {requested.name}; a person must {action}"
    )
