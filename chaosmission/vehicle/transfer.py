"""What a vehicle is sent and what it hands back: MissionRaw items, and their comparison.

Everything goes through mavsdk's MissionRaw plugin, never the high-level Mission plugin: that
one renumbers items, and against ArduPilot it puts the first waypoint into slot 0, which
ArduPilot overwrites with home. MissionRaw sends MISSION_ITEM_INT exactly as given.

A transfer is only reported as done once the vehicle's own copy, downloaded again, matches
what was sent item by item (:func:`compare_readback`); this module says what "matches" means
per firmware (:func:`stored_as`: the fields each firmware is documented to rewrite) and turns
items into MissionRaw's and back. It holds no link: :mod:`chaosmission.vehicle.session` does
the transfer.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np
from mavsdk.asyncio.plugins.mavlink_direct import (
    MavlinkMessage,
)
from mavsdk.asyncio.plugins.mission_raw import MissionItem as RawItem

from chaosmission.core.errors import (
    ReadbackMismatch,
    VehicleMismatch,
)
from chaosmission.core.items import MAV, MissionBundle, MissionItem

#: Altitudes read back within this of what was sent count as equal (metres).
ALTITUDE_TOLERANCE_M = 0.01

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


ProgressCallback = Callable[[str, int, int], None]
"""``on_progress(stage_name, items_done, items_total)`` while the mission items go out."""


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
