"""What the vehicle itself says beside mavsdk's mission transfer, and where mavsdk's logs go.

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
import time
from collections.abc import AsyncIterator
from dataclasses import dataclass, field

from mavsdk import LogLevel, log_subscribe
from mavsdk.asyncio.plugins.mavlink_direct import (
    MavlinkDirectAsync,
)

from chaosmission.core.items import MAV

#: No heartbeat for this long means the link is gone. MAVSDK itself says 3 s, but at 20 %
#: loss three 1 Hz heartbeats in a row go missing often enough (about once in two minutes)
#: to call a merely lossy link lost; five in a row is rare (once in an hour).
HEARTBEAT_LOST_AFTER_S = 5.0


def route_mavsdk_logs() -> None:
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
