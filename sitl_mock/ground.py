"""A minimal pymavlink ground station: the reference client the mock is tested with.

It speaks the mission protocol the plain way (no retries of its own unless asked), so a
test can see exactly what the vehicle does: ``skip_first`` leaves chosen items unsent the
first time they are requested, as if the link had lost them, and the vehicle has to ask
again. It is also handy to cross-check another uploader against the same vehicle.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from chaosmission.core.items import MissionItem
from sitl_mock.link import MAV, Endpoint, open_endpoint
from sitl_mock.missions import item_from_message, item_int_message


@dataclass
class UploadResult:
    """The final MISSION_ACK type (None: timed out) and how often each seq was requested."""

    result: int | None
    requests: Counter[int] = field(default_factory=Counter)


class GroundStation:
    """Talks to one vehicle (``target`` = system, component) over a MAVLink 2 endpoint."""

    def __init__(
        self,
        url: str,
        system_id: int = 255,
        component_id: int = 190,
        target: tuple[int, int] = (1, 1),
    ) -> None:
        self.endpoint: Endpoint = open_endpoint(url, system_id, component_id)
        self.target = target

    def close(self) -> None:
        """Close the link."""
        self.endpoint.close()

    def __enter__(self) -> GroundStation:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def send(self, msg: Any) -> None:
        """Send one message."""
        self.endpoint.send(msg)

    def recv(self, types: str | tuple[str, ...], timeout: float, condition: Any = None) -> Any:
        """The next message of ``types`` (see :meth:`Endpoint.recv_match`)."""
        return self.endpoint.recv_match(types, timeout, condition)

    def wait_heartbeat(self, timeout: float = 3.0) -> Any:
        """The vehicle's first heartbeat (None if none within ``timeout``)."""
        return self.recv("HEARTBEAT", timeout, lambda m: m.get_srcSystem() == self.target[0])

    def item_message(self, item: MissionItem, mission_type: int, legacy: bool = False) -> Any:
        """MISSION_ITEM_INT (or the deprecated float MISSION_ITEM) for ``item``."""
        system, component = self.target
        if legacy:
            return MAV.MAVLink_mission_item_message(
                system, component, item.seq, item.frame, item.command, item.current,
                item.autocontinue, item.param1, item.param2, item.param3, item.param4,
                item.x / 1e7, item.y / 1e7, item.z, mission_type,
            )
        return item_int_message(item, self.target, mission_type, item.current)

    def upload(
        self,
        mission_type: int,
        items: Sequence[MissionItem],
        timeout: float = 5.0,
        skip_first: Iterable[int] = (),
        legacy: bool = False,
    ) -> UploadResult:
        """Upload ``items``; answers each request, except the first request of ``skip_first``."""
        skipped = set(skip_first)
        outcome = UploadResult(None)
        system, component = self.target
        self.send(MAV.MAVLink_mission_count_message(system, component, len(items), mission_type))
        deadline = time.monotonic() + timeout
        while (remaining := deadline - time.monotonic()) > 0:
            msg = self.recv(
                ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"), remaining,
                lambda m: m.mission_type == mission_type,
            )
            if msg is None:
                break
            if msg.get_type() == "MISSION_ACK":
                outcome.result = msg.type
                break
            outcome.requests[msg.seq] += 1
            if msg.seq in skipped:
                skipped.discard(msg.seq)
                continue
            self.send(self.item_message(items[msg.seq], mission_type, legacy))
        return outcome

    def download(self, mission_type: int, timeout: float = 5.0) -> list[MissionItem] | None:
        """All stored items of ``mission_type`` (None on a timeout)."""
        system, component = self.target
        self.send(MAV.MAVLink_mission_request_list_message(system, component, mission_type))
        count = self.recv("MISSION_COUNT", timeout, lambda m: m.mission_type == mission_type)
        if count is None:
            return None
        items: list[MissionItem] = []
        for seq in range(count.count):
            self.send(MAV.MAVLink_mission_request_int_message(system, component, seq, mission_type))
            msg = self.recv(
                "MISSION_ITEM_INT", timeout,
                lambda m, s=seq: m.seq == s and m.mission_type == mission_type,
            )
            if msg is None:
                return None
            items.append(replace(item_from_message(msg), current=msg.current))
        self.send(MAV.MAVLink_mission_ack_message(
            system, component, MAV.MAV_MISSION_ACCEPTED, mission_type
        ))
        return items

    def clear(self, mission_type: int, timeout: float = 3.0) -> int | None:
        """MISSION_CLEAR_ALL; the ACK's result (None on a timeout)."""
        system, component = self.target
        self.send(MAV.MAVLink_mission_clear_all_message(system, component, mission_type))
        ack = self.recv("MISSION_ACK", timeout, lambda m: m.mission_type == mission_type)
        return None if ack is None else ack.type

    def command(self, command: int, *params: float, timeout: float = 3.0) -> int | None:
        """COMMAND_LONG with up to 7 params; the COMMAND_ACK result (None on a timeout)."""
        values = [*params, *([0.0] * (7 - len(params)))]
        system, component = self.target
        self.send(MAV.MAVLink_command_long_message(system, component, command, 0, *values))
        ack = self.recv("COMMAND_ACK", timeout, lambda m: m.command == command)
        return None if ack is None else ack.result
