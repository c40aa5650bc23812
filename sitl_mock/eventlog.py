"""The vehicle's log: one line per thing it did, to a file and (events only) to memory.

Messages in and out are summarised as ``NAME field=value ...`` so that a failed test or a
puzzled user can read exactly what was exchanged; state changes, mission events, faults
and fence breaches are kept in memory as well, for tests to assert on.
"""

from __future__ import annotations

import threading
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from sitl_mock.config import SimulatorError

MESSAGE_KINDS = ("IN", "OUT")


@dataclass(frozen=True)
class Event:
    """One logged event (not a message): kind (STATE, MISSION, FENCE, FAULT, ...) and text."""

    sim_time: float
    kind: str
    text: str


def summarise(msg: Any) -> str:
    """``NAME a=1 b=2.5 ...`` with the sender's ids: compact but complete."""
    fields = msg.to_dict()
    name = fields.pop("mavpackettype", msg.get_type())
    parts = [f"{key}={_short(value)}" for key, value in fields.items()]
    return f"{name} [{msg.get_srcSystem()}:{msg.get_srcComponent()}] " + " ".join(parts)


def _short(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.7g}"
    if isinstance(value, (bytes, bytearray)):
        return value.hex()
    return str(value)


class EventLog:
    """Thread-safe log; counts message types both ways."""

    def __init__(self, path: str | None) -> None:
        self._lock = threading.Lock()
        self._file: TextIO | None = None
        if path:
            try:  # kept open for the vehicle's lifetime and closed by close()
                self._file = Path(path).open("w", encoding="utf-8")  # noqa: SIM115
            except OSError as exc:
                raise SimulatorError(f"cannot write the log {path}: {exc.strerror}") from None
        self._start = time.monotonic()
        self.events: list[Event] = []
        self.received: Counter[str] = Counter()
        self.sent: Counter[str] = Counter()

    def message(self, direction: str, msg: Any, sim_time: float) -> None:
        """Count and (with a file) log one message; ``direction`` is IN or OUT."""
        counter = self.received if direction == "IN" else self.sent
        with self._lock:
            counter[msg.get_type()] += 1
        if self._file is not None:
            self._write(sim_time, direction, summarise(msg))

    def event(self, kind: str, text: str, sim_time: float) -> None:
        """Record a state change / mission event / fault / fence breach."""
        with self._lock:
            self.events.append(Event(sim_time, kind, text))
        self._write(sim_time, kind, text)

    def _write(self, sim_time: float, kind: str, text: str) -> None:
        if self._file is None:
            return
        wall = time.monotonic() - self._start
        with self._lock:
            self._file.write(f"{wall:9.3f} sim={sim_time:10.2f} {kind:<7} {text}\n")
            self._file.flush()

    def close(self) -> None:
        """Close the file (events stay readable)."""
        with self._lock:
            if self._file is not None:
                self._file.close()
                self._file = None
