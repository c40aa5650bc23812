"""Send a :class:`~chaosmission.core.items.MissionBundle` to a vehicle and prove it arrived.

Everything goes through mavsdk's MissionRaw plugin, never the high-level Mission plugin: that
one renumbers items, and against ArduPilot it puts the first waypoint into slot 0, which
ArduPilot overwrites with home. MissionRaw sends MISSION_ITEM_INT exactly as given.

A transfer is only reported as done once the vehicle's own copy, downloaded again, matches
what was sent item by item. Every way it can go wrong gets its own error class (and exit
code), and each message says what the vehicle holds now, because that differs by firmware:
PX4 keeps its previous mission until a new one is complete, while ArduPilot overwrites items
as they arrive once it has accepted MISSION_COUNT, so an interrupted upload leaves it holding a
partial mission.

To tell a dead link from a vehicle that merely stopped answering, and to report the vehicle's
MAV_MISSION_RESULT in words (mavsdk folds several into one result code), a
:class:`LinkWatch` listens to HEARTBEAT, MISSION_REQUEST(_INT) and MISSION_ACK alongside
mavsdk's own mission transfer.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import math
import time
from collections.abc import AsyncIterator, Awaitable, Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import TypeVar

import numpy as np
from mavsdk import LogLevel, log_subscribe
from mavsdk.asyncio import Autopilot, ComponentType, Configuration, Mavsdk, MavsdkConnectionError
from mavsdk.asyncio.plugins.mavlink_direct import (
    MavlinkDirectAsync,
    MavlinkDirectError,
    MavlinkMessage,
)
from mavsdk.asyncio.plugins.mission_raw import MissionItem as RawItem
from mavsdk.asyncio.plugins.mission_raw import (
    MissionPlan,
    MissionRaw,
    MissionRawAsync,
    MissionRawError,
    MissionRawResult,
)
from mavsdk.asyncio.plugins.param import ParamAsync, ParamError, ParamResult
from mavsdk.asyncio.system import System

from chaosmission.core.errors import (
    ConnectionFailed,
    LinkLost,
    LinkTimeout,
    MissionRejected,
    NoVehicle,
    ReadbackMismatch,
    VehicleLinkError,
    VehicleMismatch,
)
from chaosmission.core.items import MAV, MissionBundle, MissionItem
from chaosmission.vehicle.link import LinkSettings
from chaosmission.vehicle.mavsdk_timeout import set_link_timeout

#: MAVSDK sends each mission message this many times before giving up.
MAVSDK_RETRIES = 5
#: No heartbeat for this long means the link is gone. MAVSDK itself says 3 s, but at 20 %
#: loss three 1 Hz heartbeats in a row go missing often enough (about once in two minutes)
#: to call a merely lossy link lost; five in a row is rare (once in an hour).
HEARTBEAT_LOST_AFTER_S = 5.0
#: Altitudes read back within this of what was sent count as equal (metres).
ALTITUDE_TOLERANCE_M = 0.01
#: How long a refusal waits for the vehicle's MISSION_ACK, which can trail mavsdk's result.
ACK_GRACE_S = 0.3

#: In MISSION_ITEM_INT, x/y are always degrees x 1e7, so the deprecated *_INT frames mean the
#: same as the plain ones. PX4 answers a download in its "int mode" with the *_INT frames
#: (PX4 v1.15 src/modules/mavlink/mavlink_mission.cpp, format_mavlink_mission_item(): fence
#: and rally items too), and its ``current`` flag marks the mission's current seq in every
#: list (send_mission_item(): ``wp.current = (_current_seq == seq)``), which read-back never
#: compares.
_FRAME_CANON = {
    MAV.MAV_FRAME_GLOBAL_INT: MAV.MAV_FRAME_GLOBAL,
    MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: MAV.MAV_FRAME_GLOBAL_TERRAIN_ALT,
}

#: Commands ArduPilot stores with a location, and so with a frame. Every other command comes
#: back with frame 0 (MAV_FRAME_GLOBAL) whatever was sent: AP_Mission::mission_cmd_to_mavlink_int()
#: zero-initialises the packet and sets the frame only ``if (stored_in_location(cmd.id))``
#: (ArduPilot libraries/AP_Mission/AP_Mission.cpp, AP_Mission::stored_in_location()).
ARDUPILOT_LOCATION_COMMANDS = frozenset({
    MAV.MAV_CMD_NAV_WAYPOINT, MAV.MAV_CMD_NAV_LOITER_UNLIM, MAV.MAV_CMD_NAV_LOITER_TURNS,
    MAV.MAV_CMD_NAV_LOITER_TIME, MAV.MAV_CMD_NAV_LAND, MAV.MAV_CMD_NAV_TAKEOFF,
    MAV.MAV_CMD_NAV_CONTINUE_AND_CHANGE_ALT, MAV.MAV_CMD_NAV_LOITER_TO_ALT,
    MAV.MAV_CMD_NAV_SPLINE_WAYPOINT, MAV.MAV_CMD_NAV_GUIDED_ENABLE, MAV.MAV_CMD_DO_SET_HOME,
    MAV.MAV_CMD_DO_RETURN_PATH_START, MAV.MAV_CMD_DO_LAND_START, MAV.MAV_CMD_DO_GO_AROUND,
    MAV.MAV_CMD_DO_SET_ROI_LOCATION, MAV.MAV_CMD_DO_SET_ROI, MAV.MAV_CMD_NAV_VTOL_TAKEOFF,
    MAV.MAV_CMD_NAV_VTOL_LAND, MAV.MAV_CMD_NAV_PAYLOAD_PLACE,
    MAV.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    MAV.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION, MAV.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
    MAV.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, MAV.MAV_CMD_NAV_FENCE_RETURN_POINT,
    MAV.MAV_CMD_NAV_RALLY_POINT,
})


def stored_as(item: MissionItem, firmware: str) -> MissionItem:
    """The item as ``firmware`` legitimately hands it back on download.

    Only fields a firmware is documented (in its source) to rewrite change here, and never
    latitude, longitude or altitude:

    * both: a deprecated *_INT frame is its plain twin (see ``_FRAME_CANON``);
    * ArduPilot: an item without a stored location comes back in frame 0 (see
      ``ARDUPILOT_LOCATION_COMMANDS``), and NAV_LAND keeps only the sign of param4 (the
      yaw direction of Plane's deep-stall landing), returned as -1 or 1:
      AP_Mission::mavlink_int_to_mission_cmd() stores ``loiter_ccw = is_negative(param4)``
      unless param4 is NaN, and mission_cmd_to_mavlink_int() sends back
      ``loiter_ccw ? -1 : 1``.
    """
    frame = _FRAME_CANON.get(item.frame, item.frame)
    if firmware != "ardupilot":
        return replace(item, frame=frame)
    if item.command not in ARDUPILOT_LOCATION_COMMANDS:
        frame = MAV.MAV_FRAME_GLOBAL
    param4 = item.param4
    if item.command == MAV.MAV_CMD_NAV_LAND:
        param4 = -1.0 if param4 < 0 else 1.0  # NaN compares False: not negative
    return replace(item, frame=frame, param4=param4)


def autopilot_message(name: str, target: int, fields: dict[str, object]) -> MavlinkMessage:
    """MAVLink message ``name`` with ``fields``, addressed to system ``target``'s autopilot,
    for MavlinkDirect: what MissionRaw and Action do not send themselves."""
    addressed = {"target_system": target, "target_component": MAV.MAV_COMP_ID_AUTOPILOT1}
    return MavlinkMessage(message_name=name, system_id=0, component_id=0,
                          target_system_id=target, target_component_id=MAV.MAV_COMP_ID_AUTOPILOT1,
                          fields_json=json.dumps({**addressed, **fields}))


_FIRMWARE_OF_AUTOPILOT = {Autopilot.PX4: "px4", Autopilot.ARDUPILOT: "ardupilot"}

ProgressCallback = Callable[[str, int, int], None]
"""``on_progress(stage_name, items_done, items_total)`` while the mission items go out."""

T = TypeVar("T")


@dataclass(frozen=True)
class Hooks:
    """Where an upload reports as it goes: item progress, and retries on a lossy link."""

    on_progress: ProgressCallback | None = None
    on_retry: Callable[[str], None] | None = None


@dataclass(frozen=True)
class Stage:
    """One of the three transfers of a bundle: its name in messages, type and items."""

    noun: str
    mission_type: int
    items: tuple[MissionItem, ...]

    @property
    def is_are(self) -> str:
        """Return the verb that agrees with :attr:`noun` ("rally points are")."""
        return "are" if self.noun.endswith("s") else "is"


@dataclass(frozen=True)
class UploadReport:
    """What was uploaded and verified, and how long it took."""

    url: str
    firmware: str
    item_counts: dict[str, int]
    mission_upload_s: float
    total_s: float

    @property
    def mission_items_per_s(self) -> float:
        """Return mission items per second during the mission upload itself."""
        count = self.item_counts.get("mission", 0)
        return count / self.mission_upload_s if self.mission_upload_s > 0 else math.inf


def bundle_stages(bundle: MissionBundle) -> tuple[Stage, Stage, Stage]:
    """Split a bundle into its transfers in upload order: mission, geofence, rally points.

    ``current`` is set on item 0 only, as QGroundControl and MAVSDK's importer do: MAVSDK
    refuses a list without exactly one current item, and for fence and rally it has no
    meaning. Read-back does not compare it (vehicles report their own current item).
    """
    return (
        Stage("mission", MAV.MAV_MISSION_TYPE_MISSION, _with_current_first(bundle.mission)),
        Stage("geofence", MAV.MAV_MISSION_TYPE_FENCE, _with_current_first(bundle.fence)),
        Stage("rally points", MAV.MAV_MISSION_TYPE_RALLY, _with_current_first(bundle.rally)),
    )


def _with_current_first(items: Sequence[MissionItem]) -> tuple[MissionItem, ...]:
    return tuple(replace(item, current=int(index == 0)) for index, item in enumerate(items))


def check_numbering(stage: Stage, source: str) -> None:
    """Refuse a list whose ``seq`` or ``mission_type`` does not match its position and stage.

    Items go out exactly as numbered, so a renumbering bug upstream would otherwise show up
    only as a vague refusal from mavsdk.
    """
    for index, item in enumerate(stage.items):
        if item.seq != index or item.mission_type != stage.mission_type:
            raise VehicleMismatch(
                f"{source}: {stage.noun} item {index} has seq {item.seq} and mission_type "
                f"{item.mission_type}; expected seq {index} and mission_type {stage.mission_type}"
            )


def to_raw_item(item: MissionItem) -> RawItem:
    """Convert our item to mavsdk's MissionRaw item (the same MISSION_ITEM_INT fields)."""
    return RawItem(
        item.seq, item.frame, item.command, item.current, item.autocontinue,
        item.param1, item.param2, item.param3, item.param4,
        item.x, item.y, item.z, item.mission_type,
    )  # fmt: skip


def from_raw_item(raw: RawItem) -> MissionItem:
    """Convert a mavsdk MissionRaw item to our typed item."""
    return MissionItem(
        seq=int(raw.seq), frame=int(raw.frame), command=int(raw.command),
        current=int(raw.current), autocontinue=int(raw.autocontinue),
        param1=float(raw.param1), param2=float(raw.param2), param3=float(raw.param3),
        param4=float(raw.param4), x=int(raw.x), y=int(raw.y), z=float(raw.z),
        mission_type=int(raw.mission_type),
    )  # fmt: skip


def _same_float32(sent: float, got: float) -> bool:
    """Compare as the float32 the wire carries; NaN (unset) equals NaN."""
    a, b = np.float32(sent), np.float32(got)
    return bool((np.isnan(a) and np.isnan(b)) or a == b)


def _same_altitude(sent: float, got: float) -> bool:
    if math.isnan(sent) or math.isnan(got):
        return math.isnan(sent) and math.isnan(got)
    return abs(float(np.float32(sent)) - got) <= ALTITUDE_TOLERANCE_M + 1e-6


def item_difference(sent: MissionItem, got: MissionItem, firmware: str, *,
                    position_is_vehicles: bool = False) -> str:
    """Describe the first field in which a read-back item differs from the sent one, or "".

    The sent item is first turned into what ``firmware`` legitimately stores
    (:func:`stored_as`); every field is then compared exactly as the wire carries it, and
    the altitude to within ``ALTITUDE_TOLERANCE_M`` (ArduPilot stores centimetres).
    ``position_is_vehicles`` is for ArduPilot's item 0, home: the vehicle writes its own
    home there, so only command and frame must match.
    """
    expected = stored_as(sent, firmware)
    got_frame = _FRAME_CANON.get(got.frame, got.frame)
    checks: list[tuple[str, object, object, bool]] = [
        ("command", sent.command, got.command, sent.command == got.command),
        ("frame", sent.frame, got.frame, expected.frame == got_frame),
    ]
    if not position_is_vehicles:
        checks += [
            ("autocontinue", sent.autocontinue, got.autocontinue,
             sent.autocontinue == got.autocontinue),
            *((name, getattr(sent, name), getattr(got, name),
               _same_float32(getattr(expected, name), getattr(got, name)))
              for name in ("param1", "param2", "param3", "param4")),
            ("latitude (x, deg x 1e7)", sent.x, got.x, sent.x == got.x),
            ("longitude (y, deg x 1e7)", sent.y, got.y, sent.y == got.y),
            ("altitude (z)", sent.z, got.z, _same_altitude(sent.z, got.z)),
        ]  # fmt: skip
    for name, sent_value, got_value, same in checks:
        if not same:
            return f"{name} is {got_value!r} on the vehicle, {sent_value!r} was sent"
    return ""


def compare_readback(
    stage: Stage, received: Sequence[MissionItem], firmware: str, url: str
) -> None:
    """Raise :class:`ReadbackMismatch` unless ``received`` matches ``stage.items``."""
    if len(received) != len(stage.items):
        raise ReadbackMismatch(
            f"read-back from {url}: the vehicle holds {len(received)} {stage.noun} items, "
            f"{len(stage.items)} were sent; do not fly it"
        )
    home_slot = firmware == "ardupilot" and stage.mission_type == MAV.MAV_MISSION_TYPE_MISSION
    for index, (sent, got) in enumerate(zip(stage.items, received, strict=True)):
        difference = item_difference(sent, got, firmware,
                                     position_is_vehicles=home_slot and index == 0)
        if difference:
            raise ReadbackMismatch(
                f"read-back from {url}: {stage.noun} item {index} differs: {difference}; "
                "do not fly it"
            )


def describe_mission_result(code: int) -> str:
    """Put a MAV_MISSION_RESULT in words: ``MAV_MISSION_NO_SPACE (Mission items exceed ...)``."""
    entry = MAV.enums["MAV_MISSION_RESULT"].get(code)
    if entry is None:
        return f"MAV_MISSION_RESULT {code}"
    return f"{entry.name} ({entry.description.rstrip('.')})"


def _route_mavsdk_logs() -> None:
    """Send MAVSDK's console chatter to Python logging so the CLI prints only its own lines."""
    levels = {
        LogLevel.DEBUG: logging.DEBUG,
        LogLevel.INFO: logging.DEBUG,
        LogLevel.WARN: logging.INFO,
        LogLevel.ERROR: logging.WARNING,
    }
    mavsdk_log = logging.getLogger("mavsdk")

    def forward(level: LogLevel, message: str, _file: str | None, _line: int) -> bool:
        mavsdk_log.log(levels.get(level, logging.INFO), "%s", message)
        return True

    log_subscribe(forward)


@dataclass
class _StageWatch:
    """What the vehicle said about one mission type during the current transfer."""

    last_request_seq: int | None = None
    ack_type: int | None = None
    ack_event: asyncio.Event = field(default_factory=asyncio.Event)


class LinkWatch:
    """Listens beside mavsdk's mission transfer to what the vehicle itself sends.

    It keeps the time of the last HEARTBEAT (to tell a lost link from a silent protocol),
    whether the vehicle requested items (it accepted MISSION_COUNT) and its MISSION_ACK.
    Requests are only listened to around fence and rally transfers (:meth:`requests`):
    over loopback a long mission is requested faster than Python callbacks keep up with,
    and MAVSDK's progress reports tell the same for the mission (:meth:`note_request`).
    """

    _MESSAGES = ("HEARTBEAT", "MISSION_ACK")
    _REQUESTS = ("MISSION_REQUEST_INT", "MISSION_REQUEST")

    def __init__(self, direct: MavlinkDirectAsync, vehicle_sysid: int) -> None:
        self._direct = direct
        self._sysid = vehicle_sysid
        self.last_heartbeat = time.monotonic()
        self._stages: dict[int, _StageWatch] = {}
        self._accepted: set[int] = set()
        self._tasks: list[asyncio.Task[None]] = []

    def start(self) -> None:
        """Subscribe in background tasks; :meth:`stop` ends them."""
        self._tasks = [asyncio.create_task(self._listen(name)) for name in self._MESSAGES]

    async def stop(self) -> None:
        """Cancel the subscriptions and wait for them to unsubscribe."""
        for task in self._tasks:
            task.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)
        self._tasks = []

    def begin(self, mission_type: int, *, first_attempt: bool) -> None:
        """Forget what was seen for ``mission_type``; a new attempt at a transfer starts now."""
        self._stages[mission_type] = _StageWatch()
        if first_attempt:
            self._accepted.discard(mission_type)

    @contextlib.asynccontextmanager
    async def requests(self) -> AsyncIterator[None]:
        """Listen to the vehicle's item requests for the duration of the block."""
        tasks = [asyncio.create_task(self._listen(name)) for name in self._REQUESTS]
        await asyncio.sleep(0)  # let the tasks subscribe before the transfer starts
        try:
            yield
        finally:
            for task in tasks:
                task.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)

    def note_request(self, mission_type: int, seq: int) -> None:
        """Record that the vehicle asked for item ``seq`` (so it accepted MISSION_COUNT)."""
        self._stage(mission_type).last_request_seq = seq
        self._accepted.add(mission_type)

    def count_accepted(self, mission_type: int) -> bool:
        """Tell whether the vehicle requested an item (accepted MISSION_COUNT) in any attempt."""
        return mission_type in self._accepted

    def last_request_seq(self, mission_type: int) -> int | None:
        """Return the last item the vehicle asked for in the current transfer."""
        return self._stage(mission_type).last_request_seq

    async def ack(self, mission_type: int, wait_s: float) -> int | None:
        """Return the vehicle's MISSION_ACK type for ``mission_type``, waiting up to ``wait_s``."""
        stage = self._stage(mission_type)
        with contextlib.suppress(asyncio.TimeoutError):
            await asyncio.wait_for(stage.ack_event.wait(), wait_s)
        return stage.ack_type

    async def heartbeat_silence(self) -> float | None:
        """Seconds without a heartbeat if the link is lost, None if the vehicle is alive.

        Called after a transfer timed out: waits until either a fresh heartbeat arrives
        (alive) or the silence reaches :data:`HEARTBEAT_LOST_AFTER_S` (lost).
        """
        started = time.monotonic()
        while True:
            silence = time.monotonic() - self.last_heartbeat
            if silence >= HEARTBEAT_LOST_AFTER_S:
                return silence
            if self.last_heartbeat > started:
                return None
            await asyncio.sleep(0.05)

    def _stage(self, mission_type: int) -> _StageWatch:
        return self._stages.setdefault(mission_type, _StageWatch())

    async def _listen(self, name: str) -> None:
        async for message in self._direct.subscribe_message(name):
            if message.system_id == self._sysid:
                self._note(name, json.loads(message.fields_json))

    def _note(self, name: str, fields: dict[str, int]) -> None:
        if name == "HEARTBEAT":
            self.last_heartbeat = time.monotonic()
            return
        stage = self._stage(int(fields.get("mission_type", MAV.MAV_MISSION_TYPE_MISSION)))
        if name == "MISSION_ACK":
            stage.ack_type = int(fields["type"])
            stage.ack_event.set()
        else:
            self.note_request(int(fields.get("mission_type", MAV.MAV_MISSION_TYPE_MISSION)),
                              int(fields["seq"]))


class VehicleSession:
    """An open MAVSDK link to one autopilot, with the mission plugin and a :class:`LinkWatch`.

    MAVSDK calls go through their callback forms (:meth:`call`), never the asyncio
    wrapper's executor threads: a thread blocked in MAVSDK when the link is torn down never
    returns, and ``asyncio.run`` would then wait for it forever at shutdown. Calls still in
    flight are given MAVSDK's own retry time to finish before anything is destroyed.
    """

    def __init__(self, settings: LinkSettings, system: System, firmware: str | None) -> None:
        self.settings = settings
        self.system = system
        #: "px4" or "ardupilot" as the vehicle's heartbeat says; None if it is neither.
        self.firmware = firmware
        self.mission_raw = MissionRawAsync(system)
        self._direct = MavlinkDirectAsync(system)
        self.watch: LinkWatch | None = None
        self._in_flight: set[asyncio.Future[tuple[object, ...]]] = set()

    async def read_parameters(self, names: Sequence[str]) -> dict[str, float]:
        """The vehicle's values of ``names`` (those it has), through mavsdk's Param plugin.

        ArduPilot and PX4 type their parameters (float or integer), and mavsdk refuses the
        wrong type, so a float read that comes back WRONG_TYPE is read again as an integer.
        A parameter the vehicle does not have is left out; one it does not answer is a
        :class:`LinkTimeout`, since the check cannot be made then.
        """
        plugin = ParamAsync(self.system)
        try:
            values: dict[str, float] = {}
            for name in names:
                try:
                    values[name] = await self._get_parameter(plugin, name)
                except ParamError as exc:
                    if exc.result != ParamResult.DOES_NOT_EXIST:
                        raise self._parameter_error(name, "reading", exc) from None
            return values
        finally:
            plugin.destroy()

    async def set_parameter(self, name: str, value: float) -> float:
        """Set ``name`` to ``value`` in the vehicle's own type, and return what it reads back."""
        plugin = ParamAsync(self.system)
        try:
            try:
                if await self._is_integer(plugin, name):
                    await plugin.set_param_int(name, int(round(value)))
                else:
                    await plugin.set_param_float(name, float(value))
                return await self._get_parameter(plugin, name)
            except ParamError as exc:
                raise self._parameter_error(name, "setting", exc) from None
        finally:
            plugin.destroy()

    @staticmethod
    async def _get_parameter(plugin: ParamAsync, name: str) -> float:
        try:
            return float(await plugin.get_param_float(name))
        except ParamError as exc:
            if exc.result != ParamResult.WRONG_TYPE:
                raise
        return float(await plugin.get_param_int(name))

    @staticmethod
    async def _is_integer(plugin: ParamAsync, name: str) -> bool:
        try:
            await plugin.get_param_float(name)
        except ParamError as exc:
            if exc.result == ParamResult.WRONG_TYPE:
                return True
            raise
        return False

    def _parameter_error(self, name: str, doing: str, exc: ParamError) -> VehicleLinkError:
        return LinkTimeout(
            f"the vehicle at {self.settings.url} did not answer {doing} parameter {name} "
            f"({exc.result.name}); check the link, or upload with --no-param-check to skip "
            "the parameter check"
        )

    async def start_watch(self) -> None:
        """Start listening to the vehicle's own mission messages and heartbeats."""
        self.watch = LinkWatch(self._direct, await self.system.get_system_id())
        self.watch.start()

    async def close(self) -> None:
        """Let calls in flight end, stop listening, release the plugins."""
        if self._in_flight:
            drain_s = self.settings.effective_timeout_s * (MAVSDK_RETRIES + 1) + 1.0
            await asyncio.wait(set(self._in_flight), timeout=drain_s)
        if self.watch is not None:
            await self.watch.stop()
        self.mission_raw.destroy()
        self._direct.destroy()

    async def call(
        self,
        start: Callable[[Callable[..., None]], None],
        on_update: Callable[[object], None] | None = None,
    ) -> tuple[object, ...]:
        """Start a MAVSDK ``*_async`` call and await its final callback's arguments.

        ``start(callback)`` makes the call. A callback whose result is
        ``MissionRawResult.NEXT`` is a progress update, passed to ``on_update``. Cancelling
        the awaiting task leaves the call running, tracked until :meth:`close`.
        """
        loop = asyncio.get_running_loop()
        done: asyncio.Future[tuple[object, ...]] = loop.create_future()

        def settle(args: tuple[object, ...]) -> None:
            if done.done():
                return
            if args and isinstance(args[0], MissionRawResult) and args[0] == MissionRawResult.NEXT:
                if on_update is not None:
                    on_update(args[1])
                return
            done.set_result(args)

        def callback(*args: object) -> None:
            with contextlib.suppress(RuntimeError):  # the loop closed: nobody waits any more
                loop.call_soon_threadsafe(settle, args)

        start(callback)
        self._in_flight.add(done)
        done.add_done_callback(self._in_flight.discard)
        return await asyncio.shield(done)

    async def _raw_call(
        self, start: Callable[[Callable[..., None]], None], origin: str,
        on_update: Callable[[object], None] | None = None,
    ) -> tuple[object, ...]:
        """Run a MissionRaw ``*_async`` call; raise MissionRawError unless it succeeds."""
        result, *rest = await self.call(start, on_update)
        if result != MissionRawResult.SUCCESS:
            raise MissionRawError(result, origin)
        return tuple(rest)

    async def upload_verified(
        self,
        bundle: MissionBundle,
        *,
        source: str,
        capacity: Mapping[int, int] | None = None,
        hooks: Hooks | None = None,
    ) -> UploadReport:
        """Upload mission, geofence and rally points, then read all three back and compare.

        ``source`` names the bundle (its .plan file) in messages; ``capacity`` maps a
        mission type to the most items of it the vehicle stores, where that is known.
        """
        hooks = hooks or Hooks()
        started = time.monotonic()
        firmware = self._firmware_for(bundle, source)
        stages = bundle_stages(bundle)
        for stage in stages:
            check_numbering(stage, source)
        self._check_capacity(stages, capacity or {}, source)
        mission_upload_s = 0.0
        for done, stage in enumerate(stages):
            stage_started = time.monotonic()
            await self._send(stage, firmware, stages[:done], hooks)
            if stage.mission_type == MAV.MAV_MISSION_TYPE_MISSION:
                mission_upload_s = time.monotonic() - stage_started
        for stage in stages:
            received = await self._read_back(stage, hooks)
            compare_readback(stage, received, firmware, self.settings.url)
        return UploadReport(
            url=self.settings.url,
            firmware=firmware,
            item_counts={stage.noun: len(stage.items) for stage in stages},
            mission_upload_s=mission_upload_s,
            total_s=time.monotonic() - started,
        )

    def _firmware_for(self, bundle: MissionBundle, source: str) -> str:
        """Return the firmware whose rules apply; refuse a bundle planned for another one."""
        if self.firmware is not None and self.firmware != bundle.firmware:
            raise VehicleMismatch(
                f"{source} was planned for {bundle.firmware} but the vehicle at "
                f"{self.settings.url} runs {self.firmware}; plan it again for {self.firmware}"
            )
        return bundle.firmware

    def _check_capacity(
        self, stages: Sequence[Stage], capacity: Mapping[int, int], source: str
    ) -> None:
        """Refuse an empty mission, or a list longer than the vehicle is known to store."""
        if not stages[0].items:
            raise VehicleMismatch(f"{source}: the mission has no items; nothing to upload")
        for stage in stages:
            limit = capacity.get(stage.mission_type)
            if limit is not None and len(stage.items) > limit:
                raise VehicleMismatch(
                    f"{source}: the {stage.noun} has {len(stage.items)} items but the vehicle "
                    f"at {self.settings.url} stores at most {limit}; plan it within that limit"
                )

    def _stage_limit_s(self, stage: Stage) -> float:
        """Bound one transfer far beyond MAVSDK's own retries, so that nothing can hang."""
        per_message = self.settings.effective_timeout_s * (MAVSDK_RETRIES + 1)
        return 10.0 + per_message * (len(stage.items) + 2)

    async def _send(
        self,
        stage: Stage,
        firmware: str,
        already_sent: Sequence[Stage],
        hooks: Hooks,
    ) -> None:
        def consequence() -> str:
            return self._upload_consequence(stage, firmware, already_sent)

        def cancel() -> None:
            self._plugin.cancel_mission_upload()

        await self._attempts(
            stage, "uploading", consequence, lambda: self._transfer(stage, hooks), cancel, hooks
        )

    async def _attempts(
        self,
        stage: Stage,
        doing: str,
        consequence: Callable[[], str],
        transfer: Callable[[], Awaitable[T]],
        cancel: Callable[[], object],
        hooks: Hooks,
    ) -> T:
        """Run ``transfer`` up to ``settings.attempts`` times while the vehicle is heard.

        MAVSDK gives up on an item after five tries; at 20 % loss each way a 100-item list
        hits that about every other time, while the vehicle is still there. A timed-out
        transfer is therefore started again from scratch (the protocol cannot resume), but
        only while heartbeats still arrive; a refusal or a lost link ends it at once.
        """
        assert self.watch is not None
        attempts = self.settings.attempts
        for attempt in range(1, attempts + 1):
            self.watch.begin(stage.mission_type, first_attempt=attempt == 1)
            try:
                return await asyncio.wait_for(transfer(), self._stage_limit_s(stage))
            except MissionRawError as exc:
                if exc.result != MissionRawResult.TIMEOUT:
                    raise await self._explain(stage, exc.result, doing, consequence()) from None
            except asyncio.TimeoutError:
                with contextlib.suppress(MissionRawError):
                    cancel()
            error = await self._timed_out(stage, doing, consequence())
            if isinstance(error, LinkLost) or attempt == attempts:
                raise error from None
            if hooks.on_retry is not None:
                hooks.on_retry(
                    f"{doing} the {stage.noun} timed out on a lossy link; trying again "
                    f"(attempt {attempt + 1} of {attempts})"
                )
        raise AssertionError("unreachable: the last attempt returns or raises")

    @property
    def _plugin(self) -> MissionRaw:
        """The synchronous plugin under the asyncio wrapper, for its callback forms."""
        return self.mission_raw._plugin

    async def _transfer(self, stage: Stage, hooks: Hooks) -> None:
        items = [to_raw_item(item) for item in stage.items]
        assert self.watch is not None
        if stage.mission_type == MAV.MAV_MISSION_TYPE_MISSION:
            await self._upload_mission(items, hooks.on_progress)
        elif not items:
            await self._clear(stage)
        elif stage.mission_type == MAV.MAV_MISSION_TYPE_FENCE:
            async with self.watch.requests():
                await self._raw_call(
                    lambda cb: self._plugin.upload_geofence_async(items, cb), "upload_geofence"
                )
        else:
            async with self.watch.requests():
                await self._raw_call(
                    lambda cb: self._plugin.upload_rally_points_async(items, cb),
                    "upload_rally_points",
                )

    async def _upload_mission(
        self, items: list[RawItem], on_progress: ProgressCallback | None
    ) -> None:
        assert self.watch is not None
        watch = self.watch
        total = len(items)

        def update(data: object) -> None:
            progress = getattr(data, "progress", math.nan)
            if not math.isfinite(progress):
                return
            # MAVSDK reports (seq + 1) / (n + 1) as item seq is requested; 0 before that.
            requested = min(total, round(progress * (total + 1)))
            if requested > 0:
                watch.note_request(MAV.MAV_MISSION_TYPE_MISSION, requested - 1)
            if on_progress is not None:
                on_progress("mission", requested, total)

        plan = MissionPlan(items)
        await self._raw_call(
            lambda cb: self._plugin.upload_mission_with_progress_async(plan, cb),
            "upload_mission_with_progress",
            update,
        )
        if on_progress is not None:
            on_progress("mission", total, total)

    async def _clear(self, stage: Stage) -> None:
        """Empty the vehicle's list of this type: MAVSDK cannot upload zero items.

        MissionRaw has no clear for fence or rally, so MISSION_CLEAR_ALL goes out directly;
        the vehicle's MISSION_ACK (or the read-back, if the ack is lost) confirms it.
        """
        assert self.watch is not None
        message = autopilot_message("MISSION_CLEAR_ALL", await self.system.get_system_id(),
                                    {"mission_type": stage.mission_type})
        for _ in range(MAVSDK_RETRIES):
            with contextlib.suppress(MavlinkDirectError):
                await self._direct.send_message(message)
            ack = await self.watch.ack(stage.mission_type, self.settings.effective_timeout_s)
            if ack is None:
                continue
            if ack != MAV.MAV_MISSION_ACCEPTED:
                raise MissionRawError(MissionRawResult.ERROR, "MISSION_CLEAR_ALL")
            return
        raise MissionRawError(MissionRawResult.TIMEOUT, "MISSION_CLEAR_ALL")

    def _upload_consequence(
        self, stage: Stage, firmware: str, already_sent: Sequence[Stage]
    ) -> str:
        """Say what the vehicle holds after a failed upload of ``stage``."""
        assert self.watch is not None
        if firmware == "ardupilot" and self.watch.count_accepted(stage.mission_type):
            return f"the vehicle now holds a partial {stage.noun}; do not fly it"
        consequence = f"the vehicle's previous {stage.noun} {stage.is_are} unchanged"
        if already_sent:
            nouns = " and ".join(s.noun for s in already_sent)
            new = "are already the new ones" if len(already_sent) > 1 else "is already new"
            consequence += f", but its {nouns} {new}; do not fly it"
        return consequence

    async def _read_back(self, stage: Stage, hooks: Hooks) -> list[MissionItem]:
        download = {
            MAV.MAV_MISSION_TYPE_MISSION: self._plugin.download_mission_async,
            MAV.MAV_MISSION_TYPE_FENCE: self._plugin.download_geofence_async,
            MAV.MAV_MISSION_TYPE_RALLY: self._plugin.download_rallypoints_async,
        }[stage.mission_type]

        async def transfer() -> list[MissionItem]:
            try:
                raw, _user_data = await self._raw_call(download, "download")
            except MissionRawError as exc:
                if exc.result == MissionRawResult.NO_MISSION_AVAILABLE:
                    return []
                raise
            return [from_raw_item(item) for item in raw]

        def cancel() -> None:
            self._plugin.cancel_mission_download()

        def unverified() -> str:
            return "the upload is unverified; do not fly it"

        return await self._attempts(stage, "reading back", unverified, transfer, cancel, hooks)

    async def _explain(
        self, stage: Stage, result: MissionRawResult, doing: str, consequence: str
    ) -> VehicleLinkError:
        """Turn a MissionRaw failure into the one-line error the user sees."""
        if result == MissionRawResult.TIMEOUT:
            return await self._timed_out(stage, doing, consequence)
        assert self.watch is not None
        ack = await self.watch.ack(stage.mission_type, ACK_GRACE_S)
        if ack is not None and ack != MAV.MAV_MISSION_ACCEPTED:
            reason = describe_mission_result(ack)
        else:
            reason = f"mavsdk reports {result.name}"
        seq = self.watch.last_request_seq(stage.mission_type)
        uploading_item = seq is not None and doing == "uploading"
        what = f"{stage.noun} item {seq}" if uploading_item else f"the {stage.noun}"
        return MissionRejected(
            f"the vehicle at {self.settings.url} rejected {what} while {doing}: {reason}; "
            f"{consequence}"
        )

    async def _timed_out(self, stage: Stage, doing: str, consequence: str) -> VehicleLinkError:
        assert self.watch is not None
        silence = await self.watch.heartbeat_silence()
        if silence is not None:
            return LinkLost(
                f"lost the link to the vehicle at {self.settings.url} while {doing} the "
                f"{stage.noun} (no heartbeat for {silence:.1f} s); {consequence}"
            )
        timeout = self.settings.effective_timeout_s
        return LinkTimeout(
            f"the vehicle at {self.settings.url} stopped answering while {doing} the "
            f"{stage.noun} ({MAVSDK_RETRIES} tries of {timeout:g} s each; raise --timeout-s "
            f"for a slow radio); {consequence}"
        )


async def _connect(mavsdk: Mavsdk, settings: LinkSettings) -> System:
    try:
        await mavsdk.add_any_connection(settings.url)
    except MavsdkConnectionError as exc:
        raise ConnectionFailed(f"cannot open connection {settings.url}: {exc}") from None
    system = await mavsdk.first_autopilot(timeout_s=settings.connect_timeout_s)
    if system is None:
        raise NoVehicle(
            f"no autopilot heard on {settings.url} within {settings.connect_timeout_s:g} s; "
            "check --connection and that the vehicle is powered"
        )
    return system


@contextlib.asynccontextmanager
async def open_vehicle(settings: LinkSettings) -> AsyncIterator[VehicleSession]:
    """Connect to the first autopilot on ``settings.url``; closes everything on exit."""
    _route_mavsdk_logs()
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    session: VehicleSession | None = None
    try:
        if settings.timeout_s is not None:
            set_link_timeout(mavsdk, settings.timeout_s)
        system = await _connect(mavsdk, settings)
        firmware = _FIRMWARE_OF_AUTOPILOT.get(await system.autopilot_type())
        session = VehicleSession(settings, system, firmware)
        await session.start_watch()
        yield session
    finally:
        if session is not None:
            await session.close()
        mavsdk.destroy()


async def upload_bundle_async(
    bundle: MissionBundle,
    settings: LinkSettings,
    *,
    source: str,
    capacity: Mapping[int, int] | None = None,
    hooks: Hooks | None = None,
) -> UploadReport:
    """Connect, upload and verify one bundle, then disconnect."""
    async with open_vehicle(settings) as vehicle:
        return await vehicle.upload_verified(
            bundle, source=source, capacity=capacity, hooks=hooks
        )

