"""How each flavour encodes flight modes in HEARTBEAT.custom_mode and MAV_CMD_DO_SET_MODE.

PX4 packs a main mode and an AUTO sub-mode into custom_mode (main << 16 | sub << 24);
ArduCopter uses its COPTER_MODE numbers. Both tables come from pymavlink's constants,
and ground stations (mavsdk included) decode the heartbeat with the same rules, so the
flight mode a ground station shows is the one the mock is in.
"""

from __future__ import annotations

from pymavlink import mavutil

from sitl_mock.config import Flavour
from sitl_mock.flight import Mode
from sitl_mock.link import MAV

PX4_MODES: dict[Mode, tuple[int, int]] = {
    Mode.MANUAL: (mavutil.PX4_CUSTOM_MAIN_MODE_MANUAL, 0),
    Mode.HOLD: (mavutil.PX4_CUSTOM_MAIN_MODE_AUTO, mavutil.PX4_CUSTOM_SUB_MODE_AUTO_LOITER),
    Mode.GUIDED: (mavutil.PX4_CUSTOM_MAIN_MODE_AUTO, mavutil.PX4_CUSTOM_SUB_MODE_AUTO_LOITER),
    Mode.TAKEOFF: (mavutil.PX4_CUSTOM_MAIN_MODE_AUTO, mavutil.PX4_CUSTOM_SUB_MODE_AUTO_TAKEOFF),
    Mode.MISSION: (mavutil.PX4_CUSTOM_MAIN_MODE_AUTO, mavutil.PX4_CUSTOM_SUB_MODE_AUTO_MISSION),
    Mode.RTL: (mavutil.PX4_CUSTOM_MAIN_MODE_AUTO, mavutil.PX4_CUSTOM_SUB_MODE_AUTO_RTL),
    Mode.LAND: (mavutil.PX4_CUSTOM_MAIN_MODE_AUTO, mavutil.PX4_CUSTOM_SUB_MODE_AUTO_LAND),
}
# Position control with centred sticks holds position: the mock treats it as HOLD.
PX4_ALIASES: dict[tuple[int, int], Mode] = {
    (mavutil.PX4_CUSTOM_MAIN_MODE_POSCTL, 0): Mode.HOLD,
    (mavutil.PX4_CUSTOM_MAIN_MODE_AUTO, mavutil.PX4_CUSTOM_SUB_MODE_AUTO_READY): Mode.HOLD,
}
ARDUPILOT_MODES: dict[Mode, int] = {
    Mode.MANUAL: MAV.COPTER_MODE_STABILIZE,
    Mode.HOLD: MAV.COPTER_MODE_LOITER,
    Mode.GUIDED: MAV.COPTER_MODE_GUIDED,
    Mode.TAKEOFF: MAV.COPTER_MODE_GUIDED,
    Mode.MISSION: MAV.COPTER_MODE_AUTO,
    Mode.RTL: MAV.COPTER_MODE_RTL,
    Mode.LAND: MAV.COPTER_MODE_LAND,
}
# Brake and position hold stop the copter where it is; mavsdk's hold() asks for BRAKE.
ARDUPILOT_ALIASES: dict[int, Mode] = {
    MAV.COPTER_MODE_BRAKE: Mode.HOLD,
    MAV.COPTER_MODE_POSHOLD: Mode.HOLD,
}
AUTO_FLAGS = (
    MAV.MAV_MODE_FLAG_AUTO_ENABLED
    | MAV.MAV_MODE_FLAG_GUIDED_ENABLED
    | MAV.MAV_MODE_FLAG_STABILIZE_ENABLED
)
MANUAL_FLAGS = MAV.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | MAV.MAV_MODE_FLAG_STABILIZE_ENABLED


def custom_mode(flavour: Flavour, mode: Mode) -> int:
    """HEARTBEAT.custom_mode for ``mode``."""
    if flavour is Flavour.ARDUPILOT:
        return ARDUPILOT_MODES[mode]
    main, sub = PX4_MODES[mode]
    return (main << 16) | (sub << 24)


def base_mode(mode: Mode, armed: bool) -> int:
    """HEARTBEAT.base_mode: custom mode in use, armed flag, auto/manual flags."""
    flags = MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    flags |= MANUAL_FLAGS if mode is Mode.MANUAL else AUTO_FLAGS
    if armed:
        flags |= MAV.MAV_MODE_FLAG_SAFETY_ARMED
    return flags


def requested_mode(flavour: Flavour, params: tuple[float, ...]) -> Mode | None:
    """The mode a MAV_CMD_DO_SET_MODE asks for (param1 base, param2/3 custom), if known."""
    base, main, sub = int(params[0]), int(params[1]), int(params[2])
    if not base & MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return None
    if flavour is Flavour.ARDUPILOT:
        if main in ARDUPILOT_ALIASES:
            return ARDUPILOT_ALIASES[main]
        matches = [m for m, number in ARDUPILOT_MODES.items() if number == main]
        return matches[0] if matches else None
    if main != mavutil.PX4_CUSTOM_MAIN_MODE_AUTO:
        sub = 0
    if (main, sub) in PX4_ALIASES:
        return PX4_ALIASES[(main, sub)]
    matches = [m for m, pair in PX4_MODES.items() if pair == (main, sub) and m is not Mode.GUIDED]
    return matches[0] if matches else None
