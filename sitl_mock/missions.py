"""The vehicle side of the MAVLink mission protocol, for MISSION, FENCE and RALLY.

Follows mavlink.io/en/services/mission.html: upload (COUNT -> REQUEST_INT -> ITEM_INT ->
ACK), download (REQUEST_LIST -> COUNT -> REQUEST_INT -> ITEM_INT -> ACK), CLEAR_ALL, with
the receiver's timeouts: a missing item is re-requested (to the uploader's own system and
component id, taken from the MISSION_COUNT header) and a repeated last item is answered
with the ACK again, because the uploader evidently lost it. Old MISSION_ITEM/REQUEST are
accepted and answered with MISSION_ITEM_INT, as the spec asks of INT-capable systems.

The two flavours store missions as their real counterparts do: PX4 swaps an upload in
only when it is complete; ArduPilot keeps home as MISSION item 0 (overwriting whatever
arrives at seq 0) and truncates its mission the moment a MISSION_COUNT arrives, so a
failed upload leaves the items received so far. On download each hands items back as its
firmware does (:func:`as_downloaded`): PX4 in the ``*_INT`` frames, ArduPilot with frame 0
for every item it stores without a location and NAV_LAND's param4 reduced to its sign.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

from chaosmission.core.items import MissionItem
from sitl_mock.config import Flavour
from sitl_mock.link import MAV

MISSION_TYPES = (
    MAV.MAV_MISSION_TYPE_MISSION,
    MAV.MAV_MISSION_TYPE_FENCE,
    MAV.MAV_MISSION_TYPE_RALLY,
)
TYPE_NAMES = {
    MAV.MAV_MISSION_TYPE_MISSION: "mission",
    MAV.MAV_MISSION_TYPE_FENCE: "fence",
    MAV.MAV_MISSION_TYPE_RALLY: "rally",
    MAV.MAV_MISSION_TYPE_ALL: "all",
}
# The spec's recommended receiver timeout for mission items; retries are kept generous so
# that a lossy test link still completes. On a slow link the timeout grows to RTT_FACTOR
# round trips: re-requesting an item that is merely late makes the uploader send it twice,
# and mavsdk 4.1, seeing requests reordered by jitter, can lose its place in the upload.
# Only answers to a single request are timed (Karn's rule: after a repeat, which request
# was answered is unknown). Until a first round trip is measured, each timeout doubles the
# wait (up to 1 s), so that a link slower than the base timeout gets measured at all.
ITEM_TIMEOUT_S = 0.25
UNMEASURED_MAX_TIMEOUT_S = 1.0
MAX_RETRIES = 10
RTT_FACTOR = 2.0
RTT_SMOOTHING = 0.25

GLOBAL_FRAMES = frozenset(
    {
        MAV.MAV_FRAME_GLOBAL,
        MAV.MAV_FRAME_GLOBAL_INT,
        MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        MAV.MAV_FRAME_GLOBAL_TERRAIN_ALT,
        MAV.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
    }
)
# Mission commands the flight model executes; those with a position need a global frame.
POSITIONAL_MISSION_COMMANDS = frozenset(
    {
        MAV.MAV_CMD_NAV_WAYPOINT,
        MAV.MAV_CMD_NAV_TAKEOFF,
        MAV.MAV_CMD_NAV_LAND,
        MAV.MAV_CMD_NAV_LOITER_UNLIM,
        MAV.MAV_CMD_NAV_LOITER_TIME,
    }
)
# Payload commands both firmwares store (PX4 without CONDITION_YAW, which takes a waypoint's
# yaw instead); the mock stores them and flies past them.
PAYLOAD_COMMANDS = frozenset(
    {MAV.MAV_CMD_VIDEO_START_CAPTURE, MAV.MAV_CMD_VIDEO_STOP_CAPTURE,
     MAV.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, MAV.MAV_CMD_CONDITION_YAW}
)
PLAIN_MISSION_COMMANDS = frozenset(
    {MAV.MAV_CMD_DO_CHANGE_SPEED, MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH}
) | PAYLOAD_COMMANDS
FENCE_POLYGON_COMMANDS = frozenset(
    {
        MAV.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
        MAV.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    }
)
FENCE_CIRCLE_COMMANDS = frozenset(
    {MAV.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, MAV.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION}
)
FENCE_COMMANDS = (
    FENCE_POLYGON_COMMANDS | FENCE_CIRCLE_COMMANDS | {MAV.MAV_CMD_NAV_FENCE_RETURN_POINT}
)
RALLY_COMMANDS = frozenset({MAV.MAV_CMD_NAV_RALLY_POINT})

Partner = tuple[int, int]


def item_int_message(item: MissionItem, target: tuple[int, int], mission_type: int,
                     current: int) -> Any:
    """MISSION_ITEM_INT carrying ``item`` to ``target`` (system, component)."""
    return MAV.MAVLink_mission_item_int_message(
        target[0], target[1], item.seq, item.frame, item.command, current,
        item.autocontinue, item.param1, item.param2, item.param3, item.param4,
        item.x, item.y, item.z, mission_type,
    )


# The commands ArduPilot's AP_Mission::stored_in_location() lists, among those the mock
# accepts (libraries/AP_Mission/AP_Mission.cpp).
ARDUPILOT_LOCATED = POSITIONAL_MISSION_COMMANDS | FENCE_COMMANDS | RALLY_COMMANDS
PX4_INT_FRAMES = {
    MAV.MAV_FRAME_GLOBAL: MAV.MAV_FRAME_GLOBAL_INT,
    MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT: MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
}


def as_downloaded(item: MissionItem, flavour: Flavour) -> MissionItem:
    """The stored ``item`` as the flavour's firmware sends it in a download.

    PX4 (src/modules/mavlink/mavlink_mission.cpp, format_mavlink_mission_item()) answers in
    "int mode" with the ``*_INT`` frames for everything with a position. ArduPilot
    (AP_Mission::mission_cmd_to_mavlink_int()) starts from a zeroed packet and sets the
    frame only for commands stored with a location, and keeps only NAV_LAND param4's sign
    (``loiter_ccw``), sent back as -1 or 1.
    """
    if flavour is Flavour.PX4:
        return replace(item, frame=PX4_INT_FRAMES.get(item.frame, item.frame))
    frame = item.frame if item.command in ARDUPILOT_LOCATED else MAV.MAV_FRAME_GLOBAL
    param4 = item.param4
    if item.command == MAV.MAV_CMD_NAV_LAND:
        param4 = -1.0 if not math.isnan(param4) and param4 < 0 else 1.0
    if item.command in (MAV.MAV_CMD_VIDEO_START_CAPTURE, MAV.MAV_CMD_VIDEO_STOP_CAPTURE):
        return replace(item, frame=frame, param2=0.0, param3=0.0, param4=0.0)  # stream id only
    if item.command == MAV.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW:  # int8/int16 whole degrees
        return replace(item, frame=frame, **{name: float(math.trunc(value)) if math.isfinite(
            value) else 0.0 for name, value in (("param1", item.param1), ("param2", item.param2),
                                                ("param3", item.param3), ("param4", item.param4))})
    return replace(item, frame=frame, param4=param4)


def item_from_message(msg: Any) -> MissionItem:
    """A stored item from MISSION_ITEM_INT, or from the deprecated float MISSION_ITEM.

    Float latitudes/longitudes (global frames) are encoded as degrees x 1e7, like the INT
    message carries them; other frames keep param5/6 as integers.
    """
    x, y = msg.x, msg.y
    if msg.get_type() == "MISSION_ITEM":
        scale = 1e7 if msg.frame in GLOBAL_FRAMES else 1.0
        x, y = int(round(x * scale)), int(round(y * scale))
    return MissionItem(
        seq=msg.seq,
        frame=msg.frame,
        command=msg.command,
        current=0,
        autocontinue=msg.autocontinue,
        param1=msg.param1,
        param2=msg.param2,
        param3=msg.param3,
        param4=msg.param4,
        x=int(x),
        y=int(y),
        z=msg.z,
        mission_type=msg.mission_type,
    )


def _position_result(item: MissionItem) -> int:
    """Frame and coordinate checks for an item that carries a position."""
    if item.frame not in GLOBAL_FRAMES:
        return MAV.MAV_MISSION_UNSUPPORTED_FRAME
    if not -900_000_000 <= item.x <= 900_000_000:
        return MAV.MAV_MISSION_INVALID_PARAM5_X
    if not -1_800_000_000 <= item.y <= 1_800_000_000:
        return MAV.MAV_MISSION_INVALID_PARAM6_Y
    if not math.isfinite(item.z):
        return MAV.MAV_MISSION_INVALID_PARAM7
    return MAV.MAV_MISSION_ACCEPTED


def validate_item(item: MissionItem) -> int:
    """MAV_MISSION_RESULT for one item on its own (fence polygons are checked in context)."""
    if item.mission_type == MAV.MAV_MISSION_TYPE_MISSION:
        if item.command in PLAIN_MISSION_COMMANDS:
            ok_frames = GLOBAL_FRAMES | {MAV.MAV_FRAME_MISSION}
            return MAV.MAV_MISSION_ACCEPTED if item.frame in ok_frames else (
                MAV.MAV_MISSION_UNSUPPORTED_FRAME
            )
        if item.command not in POSITIONAL_MISSION_COMMANDS:
            return MAV.MAV_MISSION_UNSUPPORTED
        return _position_result(item)
    allowed = FENCE_COMMANDS if item.mission_type == MAV.MAV_MISSION_TYPE_FENCE else RALLY_COMMANDS
    if item.command not in allowed:
        return MAV.MAV_MISSION_UNSUPPORTED
    if item.command in FENCE_POLYGON_COMMANDS and not item.param1 >= 3:
        return MAV.MAV_MISSION_INVALID_PARAM1
    if item.command in FENCE_CIRCLE_COMMANDS and not item.param1 > 0:
        return MAV.MAV_MISSION_INVALID_PARAM1
    return _position_result(item)


def open_polygon(items: list[MissionItem]) -> tuple[int, float, int]:
    """(command, vertex count, vertices still missing) of the polygon the fence list ends in.

    A polygon is ``param1`` consecutive vertices of one command with the same param1.
    """
    command, count, missing = 0, 0.0, 0
    for item in items:
        if missing > 0:
            missing -= 1
        elif item.command in FENCE_POLYGON_COMMANDS:
            command, count, missing = item.command, item.param1, int(item.param1) - 1
    return command, count, missing


def fence_sequence_result(received: list[MissionItem], item: MissionItem, last: bool) -> int:
    """Whether ``item`` may follow ``received`` in a fence: polygons must be whole."""
    command, count, missing = open_polygon(received)
    if missing > 0 and (item.command != command or item.param1 != count):
        return MAV.MAV_MISSION_INVALID_PARAM1
    if last and open_polygon([*received, item])[2] > 0:
        return MAV.MAV_MISSION_INVALID_PARAM1
    return MAV.MAV_MISSION_ACCEPTED


@dataclass
class _Upload:
    """An upload in progress: who sends, what type, how many, what arrived so far."""

    mission_type: int
    count: int
    partner: Partner
    received: list[MissionItem]
    requested_at: float
    retries: int = 0


@dataclass(frozen=True)
class _Outcome:
    """How the last upload ended, to answer a repeated final item with the same ACK."""

    mission_type: int
    partner: Partner
    seq: int
    result: int


class MissionServer:
    """Stores the three mission types and runs the protocol for them.

    ``send(msg)`` transmits a message; ``log(text)`` records a mission event;
    ``home_item()`` is ArduPilot's item 0; ``current_seq()`` the item flagged current on
    download; ``may_clear()`` False while the flavour refuses MISSION_CLEAR_ALL;
    ``on_change(mission_type)`` is called whenever a stored list changes.
    """

    def __init__(
        self,
        flavour: Flavour,
        capacity: int,
        reject_item: int | None,
        send: Callable[[Any], None],
        log: Callable[[str], None],
        home_item: Callable[[], MissionItem],
        current_seq: Callable[[], int],
        may_clear: Callable[[], bool],
        on_change: Callable[[int], None],
        clock: Callable[[], float] = time.monotonic,
        item_timeout_s: float = ITEM_TIMEOUT_S,
    ) -> None:
        self.flavour = flavour
        self.capacity = capacity
        self.reject_item = reject_item
        self._send = send
        self._log = log
        self._home_item = home_item
        self._current_seq = current_seq
        self._may_clear = may_clear
        self._on_change = on_change
        self._clock = clock
        self._upload: _Upload | None = None
        self._outcome: _Outcome | None = None
        self._round_trip_s: float | None = None
        self._unmeasured_backoff = 1.0
        self._base_timeout_s = item_timeout_s
        self._stores: dict[int, list[MissionItem]] = {t: [] for t in MISSION_TYPES}
        if self._keeps_home(MAV.MAV_MISSION_TYPE_MISSION):
            self._stores[MAV.MAV_MISSION_TYPE_MISSION] = [self._home_item()]

    # -- stored items ------------------------------------------------------------------

    def items(self, mission_type: int) -> list[MissionItem]:
        """A copy of the stored list of one mission type."""
        return list(self._stores[mission_type])

    def set_items(self, mission_type: int, items: list[MissionItem]) -> None:
        """Replace a stored list directly (as if uploaded), applying the flavour's home rule."""
        stored = [
            replace(it, seq=i, current=0, mission_type=mission_type)
            for i, it in enumerate(items)
        ]
        if self._keeps_home(mission_type):
            stored = [self._home_item(), *stored[1:]]
        self._store(mission_type, stored)

    @property
    def item_timeout_s(self) -> float:
        """How long to wait for a requested item before asking again."""
        base = self._base_timeout_s
        if self._round_trip_s is None:
            return min(base * self._unmeasured_backoff, max(base, UNMEASURED_MAX_TIMEOUT_S))
        return max(base, RTT_FACTOR * self._round_trip_s)

    def _measure_round_trip(self, upload: _Upload) -> None:
        """Smoothed request->item time, from items that were requested once only."""
        if upload.retries:
            return
        sample = self._clock() - upload.requested_at
        previous = sample if self._round_trip_s is None else self._round_trip_s
        self._round_trip_s = previous + RTT_SMOOTHING * (sample - previous)

    @property
    def upload_in_progress(self) -> bool:
        """True between an accepted MISSION_COUNT and the final ACK."""
        return self._upload is not None

    def _keeps_home(self, mission_type: int) -> bool:
        return self.flavour is Flavour.ARDUPILOT and mission_type == MAV.MAV_MISSION_TYPE_MISSION

    def _store(self, mission_type: int, items: list[MissionItem]) -> None:
        self._stores[mission_type] = items
        self._on_change(mission_type)

    # -- dispatch ----------------------------------------------------------------------

    def handle(self, msg: Any) -> bool:
        """Process one mission-protocol message; False if ``msg`` is not one."""
        handler = {
            "MISSION_COUNT": self._on_count,
            "MISSION_ITEM_INT": self._on_item,
            "MISSION_ITEM": self._on_item,
            "MISSION_REQUEST_LIST": self._on_request_list,
            "MISSION_REQUEST_INT": self._on_request,
            "MISSION_REQUEST": self._on_request,
            "MISSION_ACK": self._on_ack,
            "MISSION_CLEAR_ALL": self._on_clear_all,
        }.get(msg.get_type())
        if handler is None:
            return False
        handler(msg)
        return True

    def tick(self) -> None:
        """Re-request an overdue item; give the upload up after MAX_RETRIES."""
        upload = self._upload
        if upload is None or self._clock() - upload.requested_at < self.item_timeout_s:
            return
        if upload.retries >= MAX_RETRIES:
            self._log(
                f"{TYPE_NAMES[upload.mission_type]} upload timed out waiting for item "
                f"{len(upload.received)} of {upload.count}"
            )
            self._fail(upload, len(upload.received), MAV.MAV_MISSION_OPERATION_CANCELLED)
            return
        upload.retries += 1
        if self._round_trip_s is None:
            self._unmeasured_backoff *= 2.0
        self._log(f"re-requesting {TYPE_NAMES[upload.mission_type]} item {len(upload.received)}")
        self._request(upload)

    # -- upload ------------------------------------------------------------------------

    def _on_count(self, msg: Any) -> None:
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        mission_type, count = msg.mission_type, msg.count
        if mission_type not in MISSION_TYPES:
            self._ack(partner, mission_type, MAV.MAV_MISSION_UNSUPPORTED)
            return
        name = TYPE_NAMES[mission_type]
        if count > self.capacity:
            self._log(f"{name} upload of {count} items refused: capacity is {self.capacity}")
            self._ack(partner, mission_type, MAV.MAV_MISSION_NO_SPACE)
            return
        current = self._upload
        if current is not None and not current.received and (
            current.partner, current.mission_type, current.count
        ) == (partner, mission_type, count):
            self._log(f"repeated {name} MISSION_COUNT: requesting item 0 again")
            self._request(current)  # our first request was lost or is late (as PX4 does)
            return
        if current is not None:
            self._log(f"{TYPE_NAMES[current.mission_type]} upload restarted by MISSION_COUNT")
        self._upload = None
        self._log(f"{name} upload of {count} items started by {partner[0]}:{partner[1]}")
        if self._keeps_home(mission_type):
            self._store(mission_type, [self._home_item()])
        if count == 0:
            self._complete(_Upload(mission_type, 0, partner, [], self._clock()), -1)
            return
        self._upload = _Upload(mission_type, count, partner, [], self._clock())
        self._request(self._upload)

    def _on_item(self, msg: Any) -> None:
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        item = item_from_message(msg)
        upload = self._upload
        if upload is None or upload.partner != partner or upload.mission_type != item.mission_type:
            self._answer_repeat(partner, item)
            return
        expected = len(upload.received)
        if item.seq < expected:
            # A late duplicate (an answer to a repeated request): already stored, and the
            # expected item is already requested. Asking again here would make the uploader
            # send that one twice, and so on down the mission.
            return
        if item.seq >= upload.count:
            name = TYPE_NAMES[upload.mission_type]
            self._log(f"{name} item {item.seq} beyond count {upload.count}")
            self._fail(upload, item.seq, MAV.MAV_MISSION_INVALID_SEQUENCE)
            return
        if item.seq != expected:
            self._log(f"out-of-sequence item {item.seq}, re-requesting {expected}")
            self._request(upload)
            return
        self._accept_item(upload, item)

    def _accept_item(self, upload: _Upload, item: MissionItem) -> None:
        self._measure_round_trip(upload)
        last = item.seq == upload.count - 1
        result = self._item_result(upload, item, last)
        if result != MAV.MAV_MISSION_ACCEPTED:
            self._log(
                f"{TYPE_NAMES[upload.mission_type]} item {item.seq} (command {item.command}, "
                f"frame {item.frame}) rejected: {_result_name(result)}"
            )
            self._fail(upload, item.seq, result)
            return
        upload.received.append(item)
        if self._keeps_home(upload.mission_type):
            kept = self._home_item() if item.seq == 0 else item
            stored = self._stores[upload.mission_type]
            self._stores[upload.mission_type] = [*stored[: item.seq], kept]
        if last:
            self._complete(upload, item.seq)
        else:
            upload.retries = 0
            self._request(upload)

    def _item_result(self, upload: _Upload, item: MissionItem, last: bool) -> int:
        if self.reject_item is not None and item.seq == self.reject_item:
            return MAV.MAV_MISSION_ERROR
        if self._keeps_home(upload.mission_type) and item.seq == 0:
            return MAV.MAV_MISSION_ACCEPTED  # overwritten with home anyway
        result = validate_item(item)
        if result == MAV.MAV_MISSION_ACCEPTED and upload.mission_type == MAV.MAV_MISSION_TYPE_FENCE:
            result = fence_sequence_result(upload.received, item, last)
        return result

    def _complete(self, upload: _Upload, last_seq: int) -> None:
        self._upload = None
        if self._keeps_home(upload.mission_type):
            self._on_change(upload.mission_type)
        else:
            self._store(upload.mission_type, list(upload.received))
        self._log(f"{TYPE_NAMES[upload.mission_type]} upload of {upload.count} items accepted")
        self._outcome = _Outcome(
            upload.mission_type, upload.partner, last_seq, MAV.MAV_MISSION_ACCEPTED
        )
        self._ack(upload.partner, upload.mission_type, MAV.MAV_MISSION_ACCEPTED)

    def _fail(self, upload: _Upload, seq: int, result: int) -> None:
        """Abort: PX4 keeps its previous list; ArduPilot's mission stays truncated."""
        self._upload = None
        if self._keeps_home(upload.mission_type):
            self._on_change(upload.mission_type)
        self._outcome = _Outcome(upload.mission_type, upload.partner, seq, result)
        self._ack(upload.partner, upload.mission_type, result)

    def _answer_repeat(self, partner: Partner, item: MissionItem) -> None:
        """A repeat of the item that ended the last upload gets that upload's ACK again."""
        outcome = self._outcome
        if outcome is not None and (outcome.partner, outcome.mission_type, outcome.seq) == (
            partner,
            item.mission_type,
            item.seq,
        ):
            self._log(f"repeated {TYPE_NAMES[item.mission_type]} item {item.seq}: ACK again")
            self._ack(partner, item.mission_type, outcome.result)
        else:
            name = TYPE_NAMES.get(item.mission_type, str(item.mission_type))
            self._log(f"ignoring {name} item {item.seq}: no upload in progress")

    def _request(self, upload: _Upload) -> None:
        upload.requested_at = self._clock()
        self._send(
            MAV.MAVLink_mission_request_int_message(
                upload.partner[0], upload.partner[1], len(upload.received), upload.mission_type
            )
        )

    def _ack(self, partner: Partner, mission_type: int, result: int) -> None:
        self._send(MAV.MAVLink_mission_ack_message(partner[0], partner[1], result, mission_type))

    # -- download, clear ---------------------------------------------------------------

    def _on_request_list(self, msg: Any) -> None:
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        if msg.mission_type not in MISSION_TYPES:
            self._ack(partner, msg.mission_type, MAV.MAV_MISSION_UNSUPPORTED)
            return
        count = len(self._stores[msg.mission_type])
        self._log(f"{TYPE_NAMES[msg.mission_type]} download of {count} items requested")
        self._send(
            MAV.MAVLink_mission_count_message(partner[0], partner[1], count, msg.mission_type)
        )

    def _on_request(self, msg: Any) -> None:
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        if msg.mission_type not in MISSION_TYPES:
            self._ack(partner, msg.mission_type, MAV.MAV_MISSION_UNSUPPORTED)
            return
        stored = self._stores[msg.mission_type]
        if not 0 <= msg.seq < len(stored):
            self._ack(partner, msg.mission_type, MAV.MAV_MISSION_INVALID_SEQUENCE)
            return
        item = as_downloaded(stored[msg.seq], self.flavour)
        current = int(
            msg.mission_type == MAV.MAV_MISSION_TYPE_MISSION and msg.seq == self._current_seq()
        )
        self._send(item_int_message(item, partner, msg.mission_type, current))

    def _on_ack(self, msg: Any) -> None:
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        upload = self._upload
        ours = upload is not None and upload.partner == partner
        if upload is not None and ours and upload.mission_type == msg.mission_type:
            self._log(f"{TYPE_NAMES[upload.mission_type]} upload cancelled by the uploader")
            self._upload = None
            if self._keeps_home(upload.mission_type):
                self._on_change(upload.mission_type)
            return
        name = TYPE_NAMES.get(msg.mission_type, str(msg.mission_type))
        self._log(f"{name} transfer acknowledged: {_result_name(msg.type)}")

    def _on_clear_all(self, msg: Any) -> None:
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        if msg.mission_type != MAV.MAV_MISSION_TYPE_ALL and msg.mission_type not in MISSION_TYPES:
            self._ack(partner, msg.mission_type, MAV.MAV_MISSION_UNSUPPORTED)
            return
        everything = msg.mission_type == MAV.MAV_MISSION_TYPE_ALL
        clears_mission = everything or msg.mission_type == MAV.MAV_MISSION_TYPE_MISSION
        if clears_mission and not self._may_clear():
            self._log("MISSION_CLEAR_ALL denied while flying the mission")
            self._ack(partner, msg.mission_type, MAV.MAV_MISSION_DENIED)
            return
        types = MISSION_TYPES if everything else (msg.mission_type,)
        for mission_type in types:
            self._store(mission_type, [self._home_item()] if self._keeps_home(mission_type) else [])
        self._log(f"{TYPE_NAMES[msg.mission_type]} cleared")
        self._ack(partner, msg.mission_type, MAV.MAV_MISSION_ACCEPTED)


def _result_name(result: int) -> str:
    entry = MAV.enums["MAV_MISSION_RESULT"].get(result)
    return entry.name if entry is not None else str(result)
