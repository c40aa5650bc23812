"""A handful of parameters, answered the way the flavour's ground stations expect.

Ground stations read a few parameters before flying (mavsdk reads the takeoff altitude,
for instance). The table holds only what the flight model uses, as REAL32 values so that
the PX4 byte-wise and ArduPilot C-cast encodings agree; unknown names get no answer,
as on the real autopilots.
"""

from __future__ import annotations

from typing import Any

from sitl_mock.config import Flavour, VehicleConfig
from sitl_mock.link import MAV

# name -> (scale from SI unit to the parameter's unit, what it sets)
PX4_PARAMS = {"MIS_TAKEOFF_ALT": 1.0, "MPC_XY_CRUISE": 1.0, "RTL_RETURN_ALT": 1.0}
ARDUPILOT_PARAMS = {"PILOT_TKOFF_ALT": 100.0, "WPNAV_SPEED": 100.0, "RTL_ALT": 100.0}


class ParameterTable:
    """Takeoff altitude, cruise speed and RTL altitude under the flavour's names."""

    def __init__(self, config: VehicleConfig) -> None:
        self._scales = PX4_PARAMS if config.flavour is Flavour.PX4 else ARDUPILOT_PARAMS
        names = list(self._scales)
        si_values = (config.takeoff_altitude, config.speed, config.rtl_altitude)
        self._values = {
            name: value * self._scales[name] for name, value in zip(names, si_values, strict=True)
        }
        self._takeoff, self._cruise, self._rtl = names

    def takeoff_altitude(self) -> float:
        """Takeoff altitude above home in metres."""
        return self._si(self._takeoff)

    def cruise_speed(self, current: float) -> float:
        """The cruise speed parameter in m/s (``current`` if it is not positive)."""
        speed = self._si(self._cruise)
        return speed if speed > 0 else current

    def rtl_altitude(self) -> float:
        """RTL altitude in metres."""
        return self._si(self._rtl)

    def _si(self, name: str) -> float:
        return self._values[name] / self._scales[name]

    def handle(self, msg: Any) -> list[Any]:
        """PARAM_VALUE replies to PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET."""
        kind = msg.get_type()
        names = list(self._values)
        if kind == "PARAM_REQUEST_LIST":
            return [self._value(name) for name in names]
        if kind == "PARAM_REQUEST_READ":
            if 0 <= msg.param_index < len(names):
                return [self._value(names[msg.param_index])]
            return [self._value(msg.param_id)] if msg.param_id in self._values else []
        if kind == "PARAM_SET" and msg.param_id in self._values:
            self._values[msg.param_id] = float(msg.param_value)
            return [self._value(msg.param_id)]
        return []

    def _value(self, name: str) -> Any:
        names = list(self._values)
        return MAV.MAVLink_param_value_message(
            name.encode(), self._values[name], MAV.MAV_PARAM_TYPE_REAL32, len(names),
            names.index(name),
        )
