"""Fly an uploaded sortie on a (simulated) vehicle and record what the vehicle did.

This is the flight half of ``chaosmission fly --sim``, and what the tests and
``bench/sitl_flights.py`` fly PX4 and ArduPilot SITL with: arm (retrying while the
autopilot's pre-arm checks still refuse, as both do for the first half-minute after boot),
start the mission the way each firmware wants it, and record the vehicle's own position
reports with its own clock (GLOBAL_POSITION_INT ``time_boot_ms``, simulated time on a
simulator) until it disarms after landing.

* PX4: arm, then MissionRaw's start_mission (mode AUTO.MISSION).
* ArduPilot: GUIDED mode, arm, then MAV_CMD_MISSION_START. Copter will not arm in AUTO, and
  switching an armed copter to AUTO on the ground does not take off with the throttle low
  (``ap.auto_armed``); MISSION_START sets it (ArduCopter GCS_Mavlink.cpp).

The record gives the flown time (arming to disarming, what a battery sees) and the flown
track's closest approach to the fence and no-fly zones, which a plan promises to keep
above its margins.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import sys
import time
from dataclasses import dataclass, field

import numpy as np
import shapely
from mavsdk.asyncio.plugins.action import ActionAsync, ActionError
from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync, MavlinkMessage
from mavsdk.asyncio.plugins.mission_raw import MissionRawError
from tqdm import tqdm

from chaosmission.core.errors import FlightFailed, LinkLost
from chaosmission.core.items import MAV, MissionBundle
from chaosmission.field.fence import fence_polygons
from chaosmission.field.projection import LocalFrame
from chaosmission.vehicle.session import VehicleSession
from chaosmission.vehicle.transfer import autopilot_message

POSITION_RATE_HZ = 10.0
#: How long to keep asking a freshly booted autopilot to arm (wall seconds).
ARM_RETRY_S = 180.0
ARM_RETRY_EVERY_S = 1.0
#: ArduCopter's GUIDED mode number (custom_mode).
ARDUCOPTER_GUIDED = 4


@dataclass(frozen=True)
class FlightRecord:
    """What the vehicle reported: positions with its own clock, when it was armed and
    disarmed, and when it first reported each mission item reached (by seq)."""

    time_s: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    alt_m: np.ndarray
    armed_s: float
    disarmed_s: float
    reached_s: dict[int, float] = field(default_factory=dict)

    @property
    def flown_s(self) -> float:
        """Arming to disarming, on the vehicle's clock."""
        return self.disarmed_s - self.armed_s

    def outside_fence(self, bundle: MissionBundle) -> tuple[float, float] | None:
        """The first (lat, lon) outside the inclusion fence or inside a no-fly zone."""
        inclusions, exclusions = fence_polygons(bundle.fence)
        if not inclusions and not exclusions:
            return None
        points = shapely.points(self.lon, self.lat)
        bad = np.zeros(len(points), dtype=bool)
        if inclusions:
            bad |= ~shapely.covers(shapely.union_all(inclusions), points)
        for zone in exclusions:
            bad |= shapely.within(points, zone)
        if not bad.any():
            return None
        first = int(np.flatnonzero(bad)[0])
        return float(self.lat[first]), float(self.lon[first])

    def clearances_m(self, bundle: MissionBundle) -> tuple[float, float]:
        """The closest the flown track came to the fence edge and to a no-fly zone, in
        metres (inf where there is none), in a frame centred on home."""
        inclusions, exclusions = fence_polygons(bundle.fence)
        frame = LocalFrame(lon0=bundle.home[1], lat0=bundle.home[0])
        x, y = frame.to_local(self.lon, self.lat)
        points = shapely.points(x, y)
        fence = min((float(shapely.distance(points, frame.geometry_to_local(z).boundary).min())
                     for z in inclusions), default=math.inf)
        nofly = min((float(shapely.distance(points, frame.geometry_to_local(z)).min())
                     for z in exclusions), default=math.inf)
        return fence, nofly


def _command(target: int, command: int, *params: float) -> MavlinkMessage:
    """COMMAND_LONG ``command`` to the autopilot, with ``params`` (the rest 0)."""
    values = [*params, *([0.0] * (7 - len(params)))]
    return autopilot_message("COMMAND_LONG", target, {
        "command": command, "confirmation": 0,
        **{f"param{k + 1}": float(v) for k, v in enumerate(values)}})


class _Recorder:
    """Collects GLOBAL_POSITION_INT and the armed flag from the vehicle's own messages."""

    def __init__(self, direct: MavlinkDirectAsync, sysid: int) -> None:
        self.direct, self.sysid = direct, sysid
        self.rows: list[tuple[float, float, float, float]] = []
        self.clock_s = math.nan
        self.armed = False
        self.armed_s = math.nan
        self.disarmed_s = math.nan
        self.reached_s: dict[int, float] = {}
        self._tasks: list[asyncio.Task[None]] = []

    def start(self) -> None:
        self._tasks = [asyncio.create_task(self._listen(name))
                       for name in ("GLOBAL_POSITION_INT", "HEARTBEAT", "MISSION_ITEM_REACHED")]

    async def stop(self) -> None:
        for task in self._tasks:
            task.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)

    async def _listen(self, name: str) -> None:
        async for message in self.direct.subscribe_message(name):
            if message.system_id == self.sysid:
                self._note(name, json.loads(message.fields_json))

    def _note(self, name: str, fields: dict) -> None:
        if name == "GLOBAL_POSITION_INT":
            self.clock_s = fields["time_boot_ms"] / 1000.0
            if self.armed and math.isnan(self.armed_s):  # armed before the clock was known
                self.armed_s = self.clock_s
            if fields["lat"] or fields["lon"]:
                self.rows.append((self.clock_s, fields["lat"] / 1e7, fields["lon"] / 1e7,
                                  fields["relative_alt"] / 1000.0))
            return
        if name == "MISSION_ITEM_REACHED":
            self.reached_s.setdefault(int(fields["seq"]), self.clock_s)
            return
        armed = bool(fields["base_mode"] & MAV.MAV_MODE_FLAG_SAFETY_ARMED)
        if armed and not self.armed and math.isnan(self.armed_s):
            self.armed_s = self.clock_s
        if self.armed and not armed:
            self.disarmed_s = self.clock_s
        self.armed = armed

    def record(self) -> FlightRecord:
        rows = np.array(self.rows, float).reshape(-1, 4)
        return FlightRecord(rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 3], self.armed_s,
                            self.disarmed_s, dict(self.reached_s))


async def fly_sortie(vehicle: VehicleSession, firmware: str, limit_s: float,
                     bar: bool = False, rtl_after: int | None = None) -> FlightRecord:
    """Arm, start the uploaded mission and record the flight until the vehicle disarms.

    ``limit_s`` bounds the flight in wall seconds. Fails on a lost link, a refusal to arm
    (after :data:`ARM_RETRY_S`) or to start, and a flight that outlasts ``limit_s``. With
    ``rtl_after``, the flight is cut short by an RTL once that item is reached, as an
    operator (or a failsafe) would.
    """
    direct = MavlinkDirectAsync(vehicle.system)
    action = ActionAsync(vehicle.system)
    sysid = await vehicle.system.get_system_id()
    recorder = _Recorder(direct, sysid)
    recorder.start()
    try:
        with contextlib.suppress(Exception):  # a vehicle may stream at its own rate
            await direct.send_command(_command(
                sysid, MAV.MAV_CMD_SET_MESSAGE_INTERVAL, MAV.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                1e6 / POSITION_RATE_HZ))
        await _arm(vehicle, action, direct, sysid, firmware)
        await _start_mission(vehicle, direct, sysid, firmware)
        interrupt = None if rtl_after is None else asyncio.create_task(
            _return_after(recorder, action, rtl_after))
        try:
            await _until_disarmed(vehicle, recorder, limit_s, bar)
        finally:
            if interrupt is not None:
                interrupt.cancel()
                await asyncio.gather(interrupt, return_exceptions=True)
    finally:
        await recorder.stop()
        action.destroy()
        direct.destroy()
    if not recorder.rows:
        raise FlightFailed(f"the vehicle at {vehicle.settings.url} reported no positions")
    return recorder.record()


async def _arm(vehicle: VehicleSession, action: ActionAsync, direct: MavlinkDirectAsync,
               sysid: int, firmware: str) -> None:
    """Arm, asking again while pre-arm checks still refuse (a freshly booted autopilot)."""
    deadline = time.monotonic() + ARM_RETRY_S
    while True:
        if firmware == "ardupilot":
            with contextlib.suppress(Exception):
                await direct.send_command(_command(
                    sysid, MAV.MAV_CMD_DO_SET_MODE, MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                    ARDUCOPTER_GUIDED))
        try:
            await action.arm()
            return
        except ActionError as exc:
            if time.monotonic() > deadline:
                raise FlightFailed(f"the vehicle at {vehicle.settings.url} refused to arm: "
                                   f"{exc.result.name}") from None
        await asyncio.sleep(ARM_RETRY_EVERY_S)


async def _return_after(recorder: _Recorder, action: ActionAsync, seq: int) -> None:
    """Command an RTL as soon as the vehicle reports item ``seq`` reached."""
    while seq not in recorder.reached_s:
        await asyncio.sleep(0.05)
    await action.return_to_launch()


async def _start_mission(vehicle: VehicleSession, direct: MavlinkDirectAsync, sysid: int,
                         firmware: str) -> None:
    url = vehicle.settings.url
    if firmware == "ardupilot":
        ack = await direct.send_command(_command(sysid, MAV.MAV_CMD_MISSION_START, 0, 0))
        result = json.loads(ack.fields_json or "{}").get("result")
        if result != MAV.MAV_RESULT_ACCEPTED:
            raise FlightFailed(f"the vehicle at {url} did not start the mission "
                               f"(MAV_RESULT {result})")
        return
    try:
        await vehicle.mission_raw.start_mission()
    except MissionRawError as exc:
        raise FlightFailed(f"the vehicle at {url} did not start the mission: "
                           f"{exc.result.name}") from None


async def _until_disarmed(vehicle: VehicleSession, recorder: _Recorder, limit_s: float,
                          bar: bool) -> None:
    """Wait until the vehicle disarms after its flight, failing on a lost link or after
    ``limit_s`` wall seconds."""
    async def disarmed() -> None:
        while math.isnan(recorder.disarmed_s) or recorder.disarmed_s <= recorder.armed_s:
            await asyncio.sleep(0.05)

    tasks = {asyncio.create_task(disarmed()), asyncio.create_task(_link_lost(vehicle)),
             asyncio.create_task(_progress(vehicle, bar))}
    try:
        done, _pending = await asyncio.wait(tasks, timeout=limit_s,
                                            return_when=asyncio.FIRST_COMPLETED)
    finally:
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
    if not done:
        raise FlightFailed(f"the mission on {vehicle.settings.url} did not end in a landing "
                           f"within {limit_s:.0f} s")
    next(iter(done)).result()


async def _progress(vehicle: VehicleSession, bar: bool) -> None:
    """Show mission progress; never ends by itself."""
    with tqdm(desc="flying mission", unit="item", file=sys.stderr, disable=not bar) as shown:
        async for progress in vehicle.mission_raw.subscribe_mission_progress():
            if progress.total > 0:
                shown.total = progress.total
                shown.update(max(0, progress.current - shown.n))
    await asyncio.Event().wait()


async def _link_lost(vehicle: VehicleSession) -> None:
    assert vehicle.watch is not None
    while True:
        silence = await vehicle.watch.heartbeat_silence()
        if silence is not None:
            raise LinkLost(
                f"lost the link to the vehicle at {vehicle.settings.url} during the flight "
                f"(no heartbeat for {silence:.1f} s)"
            )
