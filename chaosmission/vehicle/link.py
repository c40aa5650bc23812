"""How to reach a vehicle: the connection URL and its time limits, without loading mavsdk.

Kept apart from :mod:`chaosmission.vehicle.session` so that the command line can offer its link
options (and ``plan``/``show`` can run) without importing the mavsdk library.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from chaosmission.core.errors import ChaosmissionError

DEFAULT_CONNECTION = "udpin://0.0.0.0:14540"
#: MAVSDK's own per-message timeout when --timeout-s is not given.
MAVSDK_DEFAULT_TIMEOUT_S = 0.5


@dataclass(frozen=True)
class LinkSettings:
    """How to reach the vehicle: a mavsdk connection URL and the time limits on it."""

    url: str = DEFAULT_CONNECTION
    #: MAVSDK's per-message timeout; None keeps MAVSDK's default. Raise it for slow radios.
    timeout_s: float | None = None
    #: How long to wait for the first autopilot heartbeat.
    connect_timeout_s: float = 10.0
    #: Times a transfer is tried while the vehicle is still heard (see VehicleSession).
    attempts: int = 3

    def __post_init__(self) -> None:
        if not (math.isfinite(self.connect_timeout_s) and self.connect_timeout_s > 0):
            raise ChaosmissionError(
                f"--connect-timeout-s must be a positive number, not {self.connect_timeout_s}"
            )
        if self.attempts < 1:
            raise ChaosmissionError(f"--attempts must be at least 1, not {self.attempts}")

    @property
    def effective_timeout_s(self) -> float:
        """Return the per-message timeout actually in force."""
        return MAVSDK_DEFAULT_TIMEOUT_S if self.timeout_s is None else self.timeout_s
