"""Everything a mock vehicle can be told: link, flavour, kinematics, storage and faults.

One frozen dataclass holds it all so that the CLI, ``chaosmission upload --sim`` and the
tests build vehicles the same way, and so that a test's vehicle is fully described by the
value it was built from.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from pathlib import Path

from chaosmission.core.errors import ChaosmissionError
from chaosmission.planning.flight_model import ARDUPILOT_AIRSPEED_MAX_M_S

DEFAULT_URL = "udpout:127.0.0.1:14540"


class SimulatorError(ChaosmissionError):
    """A mock vehicle cannot be set up as asked (bad option, refused address, port in use)."""

    exit_code = 2


class Flavour(str, enum.Enum):
    """Which autopilot the vehicle imitates; decides heartbeat, modes and mission storage."""

    PX4 = "px4"
    ARDUPILOT = "ardupilot"


class FenceAction(str, enum.Enum):
    """What the vehicle does when its own geofence check fails."""

    REPORT = "report"
    RTL = "rtl"


class MissionEnd(str, enum.Enum):
    """What the vehicle does after the last item of a mission that has no LAND/RTL."""

    HOLD = "hold"
    LAND = "land"
    RTL = "rtl"


DEFAULT_CAPACITY = {Flavour.PX4: 500, Flavour.ARDUPILOT: 650}


@dataclass(frozen=True)
class FaultConfig:
    """Link faults, applied between the socket and the vehicle, both ways.

    Fractions are probabilities per message. ``delay_s``/``jitter_s`` hold every message
    back by ``delay_s`` plus a uniform offset in [-jitter, +jitter] (so messages can be
    reordered). ``cut_after`` stops all traffic after that many messages (in + out).
    ``reject_item`` makes any upload fail with MAV_MISSION_ERROR when item seq K arrives;
    ``cut_at_item`` instead cuts the link (silence both ways) when item seq K arrives.
    """

    drop_in: float = 0.0
    drop_out: float = 0.0
    duplicate: float = 0.0
    delay_s: float = 0.0
    jitter_s: float = 0.0
    cut_after: int | None = None
    reject_item: int | None = None
    cut_at_item: int | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("drop_in", "drop_out", "duplicate"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise SimulatorError(f"fault option {name}={value} is not a fraction in [0, 1]")
        if self.delay_s < 0 or self.jitter_s < 0:
            raise SimulatorError("fault delay and jitter must not be negative")
        if self.cut_after is not None and self.cut_after < 0:
            raise SimulatorError(f"cut_after={self.cut_after} must not be negative")


@dataclass(frozen=True)
class VehicleConfig:
    """All options of a mock vehicle (the same as the ``sim`` command line options).

    ``home`` is (lat deg, lon deg, alt AMSL m). ``speed`` is the horizontal cruise speed in
    m/s until a DO_CHANGE_SPEED; ``climb_rate`` the vertical one. ``capacity`` is the number
    of items each mission type can store (None: the flavour's default). ``time_factor``
    runs simulated time that many times faster than wall-clock time. ``item_timeout_s`` is
    how long an upload waits for a requested item before asking again (the spec's 250 ms;
    it grows on a link measured to be slower). Keep it below the uploader's own timeout.
    ``params`` overrides the flavour's default parameter values (firmware units).

    The world around the vehicle is set apart from its firmware: ``home`` is also where it
    stands at start (an autopilot's home is where it is armed). ``battery_percent`` is its
    charge at start (None: it reports none), drained while armed so that a full battery
    lasts ``battery_endurance_min``; ``gps_fix`` False gives it no fix (and no position);
    ``wind`` is (m/s, degrees it blows from): the vehicle holds its ground speed where its
    ``max_airspeed`` allows (by default ArduCopter SITL's, as the flight model has it), and
    slows down where it does not (upwind, across a strong wind).
    """

    url: str = DEFAULT_URL
    system_id: int = 1
    component_id: int = 1
    flavour: Flavour = Flavour.PX4
    home: tuple[float, float, float] = (47.397742, 8.545594, 488.0)
    speed: float = 10.0
    climb_rate: float = 3.0
    rtl_altitude: float = 30.0
    takeoff_altitude: float = 10.0
    capacity: int | None = None
    time_factor: float = 1.0
    item_timeout_s: float = 0.25
    fence_action: FenceAction = FenceAction.REPORT
    mission_end: MissionEnd = MissionEnd.HOLD
    allow_remote: bool = False
    log_path: str | None = None
    track_path: str | None = None
    faults: FaultConfig = field(default_factory=FaultConfig)
    params: dict[str, float] = field(default_factory=dict)
    battery_percent: float | None = 100.0
    battery_endurance_min: float = 20.0
    gps_fix: bool = True
    wind: tuple[float, float] | None = None
    max_airspeed: float = ARDUPILOT_AIRSPEED_MAX_M_S

    def __post_init__(self) -> None:
        object.__setattr__(self, "flavour", Flavour(self.flavour))
        object.__setattr__(self, "fence_action", FenceAction(self.fence_action))
        object.__setattr__(self, "mission_end", MissionEnd(self.mission_end))
        if not 1 <= self.system_id <= 255:
            raise SimulatorError(f"system id {self.system_id} is not in 1..255")
        if self.speed <= 0 or self.climb_rate <= 0:
            raise SimulatorError("speed and climb rate must be positive")
        if self.item_timeout_s <= 0:
            raise SimulatorError(f"item timeout {self.item_timeout_s} s must be positive")
        if self.time_factor <= 0:
            raise SimulatorError(f"time factor {self.time_factor} must be positive")
        if self.capacity is not None and self.capacity < 0:
            raise SimulatorError(f"capacity {self.capacity} must not be negative")
        if self.track_path and not Path(self.track_path).resolve().parent.is_dir():
            raise SimulatorError(f"cannot write the track {self.track_path}: no such directory")
        if self.battery_percent is not None and not 0.0 <= self.battery_percent <= 100.0:
            raise SimulatorError(f"battery {self.battery_percent} % is not in 0..100")
        if not self.battery_endurance_min > 0 or not self.max_airspeed > 0:
            raise SimulatorError("battery endurance and maximum airspeed must be positive")
        if self.wind is not None and not (self.wind[0] >= 0 and abs(self.wind[1]) < 1e9):
            raise SimulatorError(f"wind {self.wind} is not (m/s >= 0, degrees it blows from)")
        lat, lon, _alt = self.home
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            raise SimulatorError(f"home {self.home} is not a valid latitude/longitude")

    @property
    def storage_capacity(self) -> int:
        """Items storable per mission type: the explicit capacity or the flavour's default."""
        return DEFAULT_CAPACITY[self.flavour] if self.capacity is None else self.capacity
