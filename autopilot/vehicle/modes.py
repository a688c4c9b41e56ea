"""Flight (boat) modes, numbered like ArduPilot Rover so ground stations name them.

The HEARTBEAT says ``MAV_AUTOPILOT_ARDUPILOTMEGA`` with ``MAV_TYPE_SURFACE_BOAT``: QGroundControl
then loads its ArduRover plugin, Mission Planner its Rover mode list and MAVProxy/pymavlink
``mode_mapping_rover``, and all of them show "HOLD", "AUTO" … for our ``custom_mode`` numbers and
send those numbers back in SET_MODE / MAV_CMD_DO_SET_MODE. With ``MAV_AUTOPILOT_GENERIC`` they
would show only raw numbers.

Standard modes (MAV_STANDARD_MODE, development.xml) map where the meaning matches:
``POSITION_HOLD`` ↔ LOITER (hold a position against current and wind), ``MISSION`` ↔ AUTO,
``SAFE_RECOVERY`` ↔ RTL; HOLD, MANUAL and GUIDED have no standard counterpart (``NON_STANDARD``).
"""

from __future__ import annotations

import enum

from pymavlink.dialects.v20 import all as mavlink2


class Mode(enum.IntEnum):
    """ArduPilot Rover custom-mode numbers."""

    MANUAL = 0
    HOLD = 4
    LOITER = 5
    AUTO = 10
    RTL = 11
    GUIDED = 15

    @property
    def moves(self) -> bool:
        """True for the modes in which the autopilot drives the boat by itself."""
        return self in (Mode.LOITER, Mode.AUTO, Mode.RTL, Mode.GUIDED)


STANDARD_TO_MODE: dict[int, Mode] = {
    mavlink2.MAV_STANDARD_MODE_POSITION_HOLD: Mode.LOITER,
    mavlink2.MAV_STANDARD_MODE_MISSION: Mode.AUTO,
    mavlink2.MAV_STANDARD_MODE_SAFE_RECOVERY: Mode.RTL,
}
MODE_TO_STANDARD: dict[Mode, int] = {m: s for s, m in STANDARD_TO_MODE.items()}

# Order of AVAILABLE_MODES (index 1..n).
MODE_ORDER: tuple[Mode, ...] = (
    Mode.MANUAL,
    Mode.HOLD,
    Mode.LOITER,
    Mode.AUTO,
    Mode.RTL,
    Mode.GUIDED,
)


def mode_from_number(custom_mode: int) -> Mode | None:
    try:
        return Mode(int(custom_mode))
    except ValueError:
        return None


def allowed_modes_text() -> str:
    return ", ".join(f"{m.name}={m.value}" for m in MODE_ORDER)
