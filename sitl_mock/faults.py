"""A lossy, duplicating, delaying, cuttable link in front of an :class:`Endpoint`.

Faults are drawn from seeded RNGs, one per direction and message type, so that which
MISSION_ITEM_INT is lost does not depend on how many heartbeats and telemetry messages
happened to pass before it: a failing test replays exactly. Incoming faults act on
decoded messages, outgoing ones on encoded frames (a duplicate is then the very same
frame, sequence number included, as a real link would deliver it twice).
"""

from __future__ import annotations

import heapq
import itertools
import random
import time
from collections.abc import Callable
from typing import Any

from sitl_mock.config import FaultConfig
from sitl_mock.link import Endpoint

IN, OUT = "in", "out"


class FaultyLink:
    """Sends and receives through ``endpoint``, applying ``faults`` both ways."""

    def __init__(
        self,
        endpoint: Endpoint,
        faults: FaultConfig,
        on_fault: Callable[[str], None],
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.endpoint = endpoint
        self._faults = faults
        self._rngs: dict[tuple[str, str], random.Random] = {}
        self._on_fault = on_fault
        self._clock = clock
        self._held: list[tuple[float, int, str, Any]] = []
        self._order = itertools.count()
        self._passed = 0
        self.cut = False

    def send(self, msg: Any) -> bool:
        """Queue ``msg`` for sending; False if the fault model swallowed it."""
        frame = self.endpoint.pack(msg)
        if not self._admit(OUT, msg.get_type(), self._faults.drop_out):
            return False
        for _copy in range(self._copies(OUT, msg.get_type())):
            self._hold(OUT, msg.get_type(), frame)
        self._flush_due()
        return True

    def poll(self, timeout: float) -> list[Any]:
        """Messages that arrived (after faults) within ``timeout`` s; also flushes due sends."""
        wait = timeout
        if self._held:
            wait = max(0.0, min(timeout, self._held[0][0] - self._clock()))
        arrived = [] if self.cut else self.endpoint.poll(wait)
        for msg in arrived:
            if self._admit(IN, msg.get_type(), self._faults.drop_in):
                for _copy in range(self._copies(IN, msg.get_type())):
                    self._hold(IN, msg.get_type(), msg)
        return self._flush_due()

    def cut_now(self, reason: str) -> None:
        """Stop all traffic both ways from now on (messages held back are lost too)."""
        if not self.cut:
            self.cut = True
            self._held.clear()
            self._on_fault(f"link cut: {reason}")

    def _admit(self, direction: str, name: str, drop_fraction: float) -> bool:
        if self.cut:
            return False
        cut_after = self._faults.cut_after
        if cut_after is not None and self._passed >= cut_after:
            self.cut_now(f"after {self._passed} messages")
            return False
        self._passed += 1
        if drop_fraction and self._rng(direction, name).random() < drop_fraction:
            self._on_fault(f"dropped {direction} {name}")
            return False
        return True

    def _copies(self, direction: str, name: str) -> int:
        if self._faults.duplicate and self._rng(direction, name).random() < self._faults.duplicate:
            self._on_fault(f"duplicated {direction} {name}")
            return 2
        return 1

    def _rng(self, direction: str, name: str) -> random.Random:
        key = (direction, name)
        if key not in self._rngs:
            self._rngs[key] = random.Random(f"{self._faults.seed}/{direction}/{name}")
        return self._rngs[key]

    def _hold(self, direction: str, name: str, payload: Any) -> None:
        delay = self._faults.delay_s
        if self._faults.jitter_s:
            jitter = self._faults.jitter_s
            delay += self._rng(direction, name).uniform(-jitter, jitter)
        due = self._clock() + max(0.0, delay)
        heapq.heappush(self._held, (due, next(self._order), direction, payload))

    def _flush_due(self) -> list[Any]:
        """Send due frames; return due incoming messages in arrival order."""
        now = self._clock()
        incoming: list[Any] = []
        while self._held and self._held[0][0] <= now:
            _due, _n, direction, payload = heapq.heappop(self._held)
            if direction == OUT:
                self.endpoint.send_frame(payload)
            else:
                incoming.append(payload)
        return incoming
