"""What the vehicle says about itself before a sortie, read through mavsdk.

Where it stands and how good its fix is (Telemetry ``gps_info`` and ``position``), the charge
left in its battery (``battery``) and the mission item it holds as current (MissionRaw's
mission progress). Each is read from mavsdk's own subscriptions with a bound on the wait, so
that a vehicle that never sends one is a clear answer ("no fix", "no charge reported"), never
a hang. ArduPilot streams little on a link until asked, so the streams these come from are
requested first (MAV_CMD_SET_MESSAGE_INTERVAL); PX4 streams them anyway.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import time
from collections.abc import AsyncGenerator
from dataclasses import dataclass
from typing import TypeVar

from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync
from mavsdk.asyncio.plugins.telemetry import FixType, TelemetryAsync

from chaosmission.core.items import MAV
from chaosmission.vehicle.session import VehicleSession
from chaosmission.vehicle.transfer import autopilot_message

T = TypeVar("T")
#: The streams asked for, and at what rate (Hz).
STREAMS_HZ = {
    MAV.MAVLINK_MSG_ID_GPS_RAW_INT: 2.0,
    MAV.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    MAV.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    MAV.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
    MAV.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
}
#: How long a reading waits for the vehicle's stream once the position is known (seconds):
#: every stream read here comes at 1 Hz or more.
STREAM_WAIT_S = 5.0


@dataclass(frozen=True)
class Fix:
    """Where the vehicle stands and the GPS fix it has (fix type as mavsdk names it)."""

    fix_type: str
    satellites: int
    lat: float = math.nan
    lon: float = math.nan
    alt_amsl_m: float = math.nan

    @property
    def has_position(self) -> bool:
        """A 3D fix and a finite position (an autopilot without one reports 0, 0)."""
        return (self.fix_type in _GOOD_FIXES and math.isfinite(self.lat)
                and math.isfinite(self.lon) and (self.lat, self.lon) != (0.0, 0.0))


_GOOD_FIXES = frozenset(f.name for f in FixType if f >= FixType.FIX_3D)


async def request_streams(vehicle: VehicleSession) -> None:
    """Ask for the streams read here; a vehicle that refuses keeps its own rates."""
    direct = MavlinkDirectAsync(vehicle.system)
    sysid = await vehicle.system.get_system_id()
    async def ask(message_id: int, rate_hz: float) -> None:
        command = autopilot_message("COMMAND_LONG", sysid, {
            "command": MAV.MAV_CMD_SET_MESSAGE_INTERVAL, "confirmation": 0,
            "param1": float(message_id), "param2": 1e6 / rate_hz,
            **{f"param{k}": 0.0 for k in range(3, 8)}})
        with contextlib.suppress(Exception):
            await asyncio.wait_for(direct.send_command(command), STREAM_WAIT_S)

    try:
        await asyncio.gather(*(ask(message_id, rate) for message_id, rate in STREAMS_HZ.items()))
    finally:
        direct.destroy()


async def _first(updates: AsyncGenerator[T, None], wait_s: float,
                 good=lambda _value: True) -> T | None:
    """The first update that is ``good`` within ``wait_s`` seconds, else the last one seen
    (None if none came); the subscription ends either way."""
    deadline = time.monotonic() + wait_s
    last = None
    try:
        while (left := deadline - time.monotonic()) > 0:
            try:
                last = await asyncio.wait_for(updates.__anext__(), left)
            except (asyncio.TimeoutError, StopAsyncIteration):
                break
            if good(last):
                break
    finally:
        await updates.aclose()
    return last


async def read_fix(vehicle: VehicleSession, wait_s: float) -> Fix:
    """The vehicle's GPS fix and, with a 3D fix, its position; waits up to ``wait_s`` for a
    fix (a vehicle just switched on may take a while to get one)."""
    telemetry = TelemetryAsync(vehicle.system)
    try:
        gps = await _first(telemetry.subscribe_gps_info(), wait_s,
                           lambda info: info.fix_type >= FixType.FIX_3D)
        if gps is None:
            return Fix("NO_GPS", 0)
        fix = Fix(FixType(gps.fix_type).name, int(gps.num_satellites))
        if fix.fix_type not in _GOOD_FIXES:
            return fix
        position = await _first(telemetry.subscribe_position(), wait_s,
                                lambda p: (p.latitude_deg, p.longitude_deg) != (0.0, 0.0))
        if position is None:
            return fix
        return Fix(fix.fix_type, fix.satellites, float(position.latitude_deg),
                   float(position.longitude_deg), float(position.absolute_altitude_m))
    finally:
        telemetry.destroy()


async def read_charge(vehicle: VehicleSession, wait_s: float = STREAM_WAIT_S) -> float | None:
    """The battery's remaining charge in percent, or None when the vehicle reports none."""
    telemetry = TelemetryAsync(vehicle.system)
    try:
        battery = await _first(telemetry.subscribe_battery(), wait_s,
                               lambda b: math.isfinite(b.remaining_percent))
    finally:
        telemetry.destroy()
    if battery is None or not math.isfinite(battery.remaining_percent):
        return None
    percent = float(battery.remaining_percent)
    return percent if 0.0 <= percent <= 100.0 else None


async def read_current_item(vehicle: VehicleSession,
                            wait_s: float = STREAM_WAIT_S) -> tuple[int, int] | None:
    """The mission's current item and its item count (0 where the vehicle does not say),
    from the vehicle's own MISSION_CURRENT: mavsdk's mission progress reports only changes,
    and a vehicle on the ground after an RTL changes nothing."""
    direct = MavlinkDirectAsync(vehicle.system)
    sysid = await vehicle.system.get_system_id()

    async def own() -> AsyncGenerator[dict, None]:
        async for message in direct.subscribe_message("MISSION_CURRENT"):
            if message.system_id == sysid:
                yield json.loads(message.fields_json)

    try:
        fields = await _first(own(), wait_s)
    finally:
        direct.destroy()
    if fields is None:
        return None
    return int(fields["seq"]), int(fields.get("total", 0) or 0)
