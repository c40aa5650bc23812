"""A kinematic multicopter: arm, take off, fly a mission in straight legs, land, RTL.

The body is a point in a local metric frame centred on home (x east, y north, altitude
above home). Motion is a queue of goals (straight legs, waits, an endless hold); a mission
item expands into goals and is "reached" when its last goal completes. Every advance
consumes the whole time step, across as many goals as fit, so a high time factor changes
only how often the track is sampled, never the path flown: leg end points are always
track vertices, and the geofence is checked on each flown segment.

A mission is flown on the firmware's clock: each leg, the take-off, the landing and an RTL
last as long as :mod:`chaosmission.planning.flight_model` says the real autopilot takes for them
(the model PX4 and ArduPilot SITL confirm; docs/flight-model.md), at a constant speed
along the straight leg. So a flight on the mock takes as long as one on the real
firmware, while its track stays the planned line (the real vehicles stray up to the
tracking allowance from it at corners, which the mock does not imitate).
"""

from __future__ import annotations

import enum
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from chaosmission.core.items import POSITIONAL_COMMANDS, MissionItem, is_ardupilot_home
from chaosmission.field.projection import LocalFrame
from chaosmission.planning.flight_model import FlightModel
from sitl_mock.config import FenceAction, Flavour, MissionEnd, VehicleConfig
from sitl_mock.fence import Geofence
from sitl_mock.link import MAV
from sitl_mock.missions import PAYLOAD_COMMANDS

ABSOLUTE_FRAMES = frozenset({MAV.MAV_FRAME_GLOBAL, MAV.MAV_FRAME_GLOBAL_INT})
EPSILON_S = 1e-9
# Track samples within a leg (leg end points are always recorded): enough to draw it and to
# time it, without growing by a point per loop turn on a long real-time flight.
TRACK_SAMPLE_S = 0.5


class Mode(str, enum.Enum):
    """Flight modes common to both flavours (each encodes them in its own custom_mode)."""

    MANUAL = "MANUAL"
    HOLD = "HOLD"
    GUIDED = "GUIDED"
    TAKEOFF = "TAKEOFF"
    MISSION = "MISSION"
    RTL = "RTL"
    LAND = "LAND"


@dataclass(frozen=True)
class TrackPoint:
    """One point of the flown track: simulated seconds, degrees, metres AMSL."""

    time_s: float
    lat: float
    lon: float
    alt_amsl: float


@dataclass(frozen=True)
class FenceBreach:
    """Where and when the vehicle left its allowed area."""

    time_s: float
    lat: float
    lon: float
    alt_rel: float
    kind: str
    mode: str


@dataclass
class Body:
    """Position (local metres, altitude above home) and the current speed limits."""

    x: float = 0.0
    y: float = 0.0
    alt: float = 0.0
    speed: float = 10.0
    climb_rate: float = 3.0
    vx: float = 0.0
    vy: float = 0.0
    vz: float = 0.0


@dataclass
class Goal:
    """A straight leg to (x, y, alt), a wait of ``seconds``, or (both None) hold forever.

    A leg with ``duration_s`` takes that long (the firmware's time for it), else it is
    flown at the body's speed and climb rate.
    """

    x: float | None = None
    y: float | None = None
    alt: float | None = None
    seconds: float | None = None
    on_done: Callable[[], None] | None = None
    label: str = ""
    duration_s: float | None = None

    def advance(self, body: Body, dt: float) -> float | None:
        """Move ``body`` for up to ``dt`` s; the unused time once done, else None."""
        if self.x is not None and self.y is not None and self.alt is not None:
            return self._fly(body, dt)
        body.vx = body.vy = body.vz = 0.0
        if self.seconds is None:
            return None
        if self.seconds <= dt:
            leftover = dt - self.seconds
            self.seconds = 0.0
            return leftover
        self.seconds -= dt
        return None

    def _fly(self, body: Body, dt: float) -> float | None:
        assert self.x is not None and self.y is not None and self.alt is not None
        dx, dy, dz = self.x - body.x, self.y - body.y, self.alt - body.alt
        needed = max(math.hypot(dx, dy) / body.speed, abs(dz) / body.climb_rate)
        if self.duration_s is not None:
            needed = max(self.duration_s, EPSILON_S)
            self.duration_s -= min(dt, self.duration_s)
        if needed <= dt:
            body.x, body.y, body.alt = self.x, self.y, self.alt
            body.vx = body.vy = body.vz = 0.0
            return dt - needed
        fraction = dt / needed
        body.vx, body.vy, body.vz = dx / needed, dy / needed, dz / needed
        body.x += dx * fraction
        body.y += dy * fraction
        body.alt += dz * fraction
        return None


@dataclass
class FlightEvents:
    """What the flight tells the outside world (MAVLink messages and the log)."""

    item_reached: Callable[[int], None]
    current_changed: Callable[[int], None]
    log: Callable[[str, str], None]
    mode_changed: Callable[[], None]


@dataclass
class Flight:
    """Arming, modes, mission execution, track and fence of one vehicle."""

    config: VehicleConfig
    mission: Callable[[], list[MissionItem]]
    events: FlightEvents
    parameters: Callable[[], dict[str, float]] = dict
    frame: LocalFrame = field(init=False)
    body: Body = field(init=False)
    takeoff_altitude: float = field(init=False)
    rtl_altitude: float = field(init=False)
    mode: Mode = Mode.HOLD
    armed: bool = False
    in_air: bool = False
    time_s: float = 0.0
    current_seq: int = 0
    mission_complete: bool = False
    track: list[TrackPoint] = field(default_factory=list)
    breaches: list[FenceBreach] = field(default_factory=list)
    _goals: deque[Goal] = field(default_factory=deque)
    _fence: Geofence | None = None
    _outside_fence: bool = False
    _item_active: bool = False
    _clock: MissionClock | None = None
    #: Charge left in percent (None: the vehicle has no battery monitor).
    battery: float | None = None

    def __post_init__(self) -> None:
        self.battery = self.config.battery_percent
        lat, lon, _alt = self.config.home
        self.frame = LocalFrame(lon0=lon, lat0=lat)
        self.body = Body(speed=self.config.speed, climb_rate=self.config.climb_rate)
        self.takeoff_altitude = self.config.takeoff_altitude
        self.rtl_altitude = self.config.rtl_altitude
        self.mode = Mode.MANUAL if self.config.flavour is Flavour.ARDUPILOT else Mode.HOLD
        self._record()

    # -- position ----------------------------------------------------------------------

    def position(self) -> tuple[float, float, float]:
        """(lat deg, lon deg, altitude above home m)."""
        lon, lat = self.frame.to_geo(np.array([self.body.x]), np.array([self.body.y]))
        return float(lat[0]), float(lon[0]), self.body.alt

    def local(self, item: MissionItem) -> tuple[float, float]:
        """An item's lat/lon in the local frame (0, 0 lat/lon means "here", as autopilots do)."""
        if item.x == 0 and item.y == 0:
            return self.body.x, self.body.y
        x, y = self.frame.to_local(np.array([item.lon_deg]), np.array([item.lat_deg]))
        return float(x[0]), float(y[0])

    def relative_alt(self, item: MissionItem) -> float:
        """An item's altitude above home (absolute frames are converted)."""
        return item.z - self.config.home[2] if item.frame in ABSOLUTE_FRAMES else item.z

    def set_fence(self, items: list[MissionItem]) -> None:
        """Rebuild the geofence after a FENCE upload or clear."""
        fence = Geofence(items, self.frame)
        self._fence = None if fence.empty else fence
        self._outside_fence = False

    # -- commands (each returns a MAV_RESULT) ------------------------------------------

    def arm(self) -> int:
        """Arm on the ground; arming in MISSION mode starts the mission (as PX4 does)."""
        if self.armed:
            return MAV.MAV_RESULT_ACCEPTED
        self.armed = True
        self.events.log("STATE", "armed")
        self._record(vertex=True)
        if self.mode is Mode.MISSION:
            self._begin_mission()
        self.events.mode_changed()
        return MAV.MAV_RESULT_ACCEPTED

    def disarm(self, force: bool) -> int:
        """Disarm on the ground; in the air only when forced (the copter then drops)."""
        if self.in_air and not force:
            return MAV.MAV_RESULT_DENIED
        if self.in_air:
            self.events.log("FLIGHT", f"force-disarmed at {self.body.alt:.1f} m: dropped")
            self.body.alt = 0.0
            self.in_air = False
        self._disarm("disarmed")
        self._record(vertex=True)
        return MAV.MAV_RESULT_ACCEPTED

    def takeoff(self, alt_rel: float) -> int:
        """Climb to ``alt_rel`` above home, then hold."""
        if not self.armed:
            return MAV.MAV_RESULT_DENIED
        alt = alt_rel if alt_rel > 0 else self.takeoff_altitude
        takeoff_mode = Mode.GUIDED if self.config.flavour is Flavour.ARDUPILOT else Mode.TAKEOFF
        self._switch(takeoff_mode)
        self._goals.clear()
        self.in_air = True
        self._goals.append(Goal(self.body.x, self.body.y, alt, label="takeoff",
                                on_done=self._after_takeoff))
        return MAV.MAV_RESULT_ACCEPTED

    def land(self) -> int:
        """Descend where the vehicle is and disarm on touchdown."""
        self._switch(Mode.LAND)
        self._goals.clear()
        self._goals.extend(self._landing_goals(self.body.x, self.body.y))
        return MAV.MAV_RESULT_ACCEPTED

    def return_to_launch(self) -> int:
        """Climb to the RTL altitude if lower, fly home, land."""
        self._switch(Mode.RTL)
        self._goals.clear()
        self._goals.extend(self._rtl_goals())
        return MAV.MAV_RESULT_ACCEPTED

    def hold(self, mode: Mode = Mode.HOLD) -> int:
        """Stop where the vehicle is."""
        self._switch(mode)
        self._goals.clear()
        return MAV.MAV_RESULT_ACCEPTED

    def set_mode(self, mode: Mode) -> int:
        """Enter a flight mode as a mode change from a ground station would."""
        actions: dict[Mode, Callable[[], int]] = {
            Mode.MISSION: self.start_mission,
            Mode.RTL: self.return_to_launch,
            Mode.LAND: self.land,
            Mode.TAKEOFF: lambda: self.takeoff(self.takeoff_altitude),
        }
        if mode in actions:
            return actions[mode]()
        return self.hold(mode)

    def start_mission(self) -> int:
        """Switch to MISSION mode; fly it now if armed, else once armed."""
        if not self._mission_items():
            return MAV.MAV_RESULT_DENIED
        self._switch(Mode.MISSION)
        if self.armed:
            self._begin_mission()
        return MAV.MAV_RESULT_ACCEPTED

    def set_current(self, seq: int) -> bool:
        """Make ``seq`` the current item (continue there on the shortest path)."""
        if not 0 <= seq < len(self.mission()):
            return False
        self.current_seq = seq
        self.mission_complete = False
        if self.mode is Mode.MISSION:
            self._goals.clear()
            self._item_active = False
        self.events.current_changed(seq)
        return True

    def mission_changed(self) -> None:
        """A new mission was stored: restart at its first item."""
        self.current_seq = 0
        self.mission_complete = False
        self._item_active = False
        if self.mode is Mode.MISSION:
            self._goals.clear()
        self.events.current_changed(self.current_seq)

    # -- mission execution -------------------------------------------------------------

    def _mission_items(self) -> list[MissionItem]:
        """The items the vehicle flies (ArduPilot's item 0 is home, never flown)."""
        items = self.mission()
        return items[1:] if self.config.flavour is Flavour.ARDUPILOT else items

    def _begin_mission(self) -> None:
        first = 1 if self.config.flavour is Flavour.ARDUPILOT else 0
        if self.mission_complete or self.current_seq < first:
            self.current_seq = first
            self.mission_complete = False
            self.events.current_changed(self.current_seq)
        self._goals.clear()
        self._item_active = False
        items = self.mission()
        starts_with_takeoff = (
            self.current_seq < len(items)
            and items[self.current_seq].command == MAV.MAV_CMD_NAV_TAKEOFF
        )
        if not self.in_air and not starts_with_takeoff:
            self.in_air = True
            self._goals.append(Goal(self.body.x, self.body.y, self.takeoff_altitude,
                                    label="implicit takeoff"))
        self._clock = MissionClock.of(self, items[self.current_seq:])
        self.events.log("MISSION", f"mission started at item {self.current_seq}")

    def _next_item_goals(self) -> bool:
        """Load the goals of the current item; False when there is nothing to fly."""
        items = self.mission()
        if self.mission_complete or self._item_active:
            return False
        if self.config.flavour is Flavour.ARDUPILOT and self.current_seq == 0:
            self.current_seq = 1  # item 0 is home, never flown
        if self.current_seq >= len(items):
            self._finish_mission()
            return False
        item = items[self.current_seq]
        self._item_active = True
        goals = self._item_goals(item)
        if not goals:
            self._item_reached(item)
            return True
        self._goals.extend(goals)
        return True

    def _item_goals(self, item: MissionItem) -> list[Goal]:
        """The goals that fly ``item``; the last one reports it reached."""
        command = item.command
        if command in PAYLOAD_COMMANDS:
            self.events.log("FLIGHT", f"payload command {command} of item {item.seq} (no "
                            "camera or gimbal in the mock)")
            return []
        if command == MAV.MAV_CMD_DO_CHANGE_SPEED:
            if item.param2 > 0:
                self.body.speed = item.param2
                self.events.log("FLIGHT", f"speed set to {item.param2:g} m/s by item {item.seq}")
            return []
        if command in (MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH, MAV.MAV_CMD_NAV_LAND):
            return self._landing_item_goals(item)
        if command == MAV.MAV_CMD_NAV_TAKEOFF:
            goals = self._takeoff_item_goals(item)
        else:
            x, y = self.local(item)
            goals = [self._windy(Goal(x, y, self.relative_alt(item), label=f"item {item.seq}",
                                      duration_s=self._leg_s(item)))]
            if command == MAV.MAV_CMD_NAV_LOITER_UNLIM:
                goals[-1].on_done = lambda: self._item_reached(item)
                return [*goals, Goal(label=f"item {item.seq} hold")]
            if item.param1 > 0:  # hold time of a waypoint, loiter time of LOITER_TIME
                goals.append(Goal(seconds=item.param1, label=f"item {item.seq} wait"))
        goals[-1].on_done = lambda: self._item_reached(item)
        return goals

    def _takeoff_item_goals(self, item: MissionItem) -> list[Goal]:
        """Climb vertically; then fly to the item's position if it has one (PX4: the take-off
        item becomes a waypoint after the climb; ArduCopter ignores its position)."""
        self.in_air = True
        alt = self.relative_alt(item)
        climb_s = None if self._clock is None else self._clock.model.takeoff_s(alt - self.body.alt)
        goals = [Goal(self.body.x, self.body.y, alt, label=f"item {item.seq} climb",
                      duration_s=climb_s)]
        if (item.x or item.y) and self.config.flavour is Flavour.PX4:
            x, y = self.local(item)
            goals.append(self._windy(Goal(x, y, alt, label=f"item {item.seq} position",
                                          duration_s=self._leg_s(item)), start=(
                                              self.body.x, self.body.y)))
        return goals

    def _landing_item_goals(self, item: MissionItem) -> list[Goal]:
        """RTL or LAND: reached on touchdown, then disarm."""
        if item.command == MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            goals = self._rtl_goals(timed=True)
        else:
            x, y = self.local(item)
            goals = [self._windy(Goal(x, y, self.body.alt, label=f"item {item.seq} approach",
                                      duration_s=self._leg_s(item)))]
            goals += self._landing_goals(x, y, timed=True)

        def reached_on_ground() -> None:
            self._item_reached(item)
            self._touchdown()

        goals[-1].on_done = reached_on_ground
        return goals

    def _item_reached(self, item: MissionItem) -> None:
        self.events.item_reached(item.seq)
        self.events.log("MISSION", f"item {item.seq} reached (command {item.command})")
        if item.command == MAV.MAV_CMD_NAV_LOITER_UNLIM:
            return
        self._item_active = False
        if self.current_seq == len(self.mission()) - 1:
            self._finish_mission()
            return
        self.current_seq += 1
        self.events.current_changed(self.current_seq)

    def _finish_mission(self) -> None:
        if self.mission_complete:
            return
        self.mission_complete = True
        self.events.log("MISSION", "mission complete")
        if not self.in_air or self.mode is not Mode.MISSION:
            return
        if self.config.mission_end is MissionEnd.LAND:
            self.land()
        elif self.config.mission_end is MissionEnd.RTL:
            self.return_to_launch()

    # -- goals for the fixed manoeuvres ------------------------------------------------

    def _leg_s(self, item: MissionItem) -> float | None:
        """How long the firmware takes for the leg ending at ``item`` (None: no clock)."""
        return None if self._clock is None else self._clock.leg_s.get(item.seq)

    def _landing_goals(self, x: float, y: float, timed: bool = False,
                       altitude: float | None = None) -> list[Goal]:
        """Descend to the ground at (x, y); ``timed`` on the firmware's clock (from
        ``altitude``, default the current one)."""
        duration = None
        if timed and self._clock is not None:
            top = self.body.alt if altitude is None else altitude
            duration = self._clock.model.landing_s(top)
        return [Goal(x, y, 0.0, label="descent", on_done=self._touchdown, duration_s=duration)]

    def _rtl_goals(self, timed: bool = False) -> list[Goal]:
        """Climb to the RTL altitude if lower, fly home, land; ``timed`` as the firmware's
        RTL: the climb at its climb rate, home at its RTL speed, its descent and landing."""
        cruise = max(self.body.alt, self.rtl_altitude)
        climb_s = home_s = None
        if timed and self._clock is not None:
            model, rise = self._clock.model, cruise - self.body.alt
            distance = math.hypot(self.body.x, self.body.y)
            whole = model.rtl_s(distance, self.body.alt)
            climb_s = rise / model.climb_rate_m_s if rise > 0 else None
            home_s = whole - (climb_s or 0.0) - model.landing_s(cruise)
        goals = [
            Goal(self.body.x, self.body.y, cruise, label="rtl climb", duration_s=climb_s),
            self._windy(Goal(0.0, 0.0, cruise, label="rtl return", duration_s=home_s)),
        ]
        return goals + self._landing_goals(0.0, 0.0, timed, cruise)

    def _after_takeoff(self) -> None:
        self.events.log("FLIGHT", f"takeoff complete at {self.body.alt:.1f} m")
        if self.mode is Mode.TAKEOFF:
            self._switch(Mode.HOLD)

    def _touchdown(self) -> None:
        self.in_air = False
        self.events.log("FLIGHT", "landed")
        if self.mode is Mode.MISSION and self._item_active:
            self._item_active = False
        self._disarm("disarmed after landing")

    def _disarm(self, why: str) -> None:
        if self.armed:
            self.armed = False
            self._goals.clear()
            self.events.log("STATE", why)
            self.events.mode_changed()
            if self.config.flavour is Flavour.ARDUPILOT:  # AP_Mission::reset() on disarm
                self.current_seq = 0
                self.mission_complete = False
                self._item_active = False
                self.events.current_changed(0)

    def _windy(self, goal: Goal, start: tuple[float, float] | None = None) -> Goal:
        """Slow a horizontal leg (from ``start``, default where the body is) where the wind
        keeps the vehicle below its cruise ground speed: into the wind, or across one that
        takes most of its airspeed to hold the track. Elsewhere it holds its ground speed."""
        assert goal.x is not None and goal.y is not None
        if self.config.wind is None:
            return goal
        x0, y0 = start or (self.body.x, self.body.y)
        distance = math.hypot(goal.x - x0, goal.y - y0)
        if distance < 1e-6:
            return goal
        limit = ground_speed_limit(self.config.wind, (goal.x - x0) / distance,
                                   (goal.y - y0) / distance, self.config.max_airspeed)
        cruise = self.body.speed
        if limit >= cruise:
            return goal
        base = goal.duration_s if goal.duration_s is not None else distance / cruise
        goal.duration_s = base + self._slowed_by_s(distance, cruise, limit)
        return goal

    def _slowed_by_s(self, distance: float, cruise: float, limit: float) -> float:
        """How much longer a straight leg of ``distance`` takes at ``limit`` than at
        ``cruise``: on the firmware's clock its ramps too are those of the lower speed (a
        short leg that never reaches ``limit`` is not slowed at all)."""
        if self._clock is None:
            return distance / limit - distance / cruise
        model, leg = self._clock.model, np.array([(0.0, 0.0), (distance, 0.0)])
        slow = replace(model, speed_m_s=limit).leg_times(leg).sum()
        return float(max(slow - replace(model, speed_m_s=cruise).leg_times(leg).sum(), 0.0))

    def _switch(self, mode: Mode) -> None:
        if mode is not self.mode:
            self.events.log("STATE", f"mode {self.mode.value} -> {mode.value}")
            self.mode = mode
            self.events.mode_changed()

    # -- time --------------------------------------------------------------------------

    def advance(self, dt: float) -> None:
        """Fly for ``dt`` simulated seconds."""
        self.time_s += dt
        if self.armed and self.battery is not None:
            drain = 100.0 * dt / (self.config.battery_endurance_min * 60.0)
            self.battery = max(0.0, self.battery - drain)
        start = (self.body.x, self.body.y)
        remaining = dt
        while remaining > EPSILON_S and self.armed:
            if not self._goals:
                if self.mode is not Mode.MISSION or not self._next_item_goals():
                    break
                continue
            goal = self._goals[0]
            leftover = goal.advance(self.body, remaining)
            if leftover is None:
                break
            self._goals.popleft()
            mode = self.mode
            self._check_fence(start, self.time_s - leftover)
            start = (self.body.x, self.body.y)
            self._record(self.time_s - leftover, vertex=True)
            if goal.on_done is not None and self.mode is mode:
                goal.on_done()
            remaining = leftover
        if not self._goals:
            self.body.vx = self.body.vy = self.body.vz = 0.0
        if self.armed or self.in_air:
            self._check_fence(start, self.time_s)
            self._record()

    def _record(self, time_s: float | None = None, vertex: bool = False) -> None:
        """Add the current position to the track (a leg end point, or a throttled sample)."""
        at = self.time_s if time_s is None else time_s
        if self.track and not vertex and at - self.track[-1].time_s < TRACK_SAMPLE_S:
            return
        lat, lon, alt = self.position()
        point = TrackPoint(at, lat, lon, alt + self.config.home[2])
        last = self.track[-1] if self.track else None
        if last is None or (last.lat, last.lon, last.alt_amsl) != (lat, lon, point.alt_amsl):
            self.track.append(point)

    def _check_fence(self, start: tuple[float, float], time_s: float) -> None:
        if self._fence is None or not self.in_air:
            return
        end = (self.body.x, self.body.y)
        violation = self._fence.first_violation(start, end)
        if violation is not None and not self._outside_fence:
            lon, lat = self.frame.to_geo(np.array([violation.x]), np.array([violation.y]))
            breach = FenceBreach(time_s, float(lat[0]), float(lon[0]), self.body.alt,
                                 violation.kind, self.mode.value)
            self.breaches.append(breach)
            self.events.log(
                "FENCE",
                f"breach ({violation.kind}) at {breach.lat:.7f},{breach.lon:.7f} "
                f"alt {breach.alt_rel:.1f} m in {self.mode.value}",
            )
            returning = self.mode in (Mode.RTL, Mode.LAND)
            if self.config.fence_action is FenceAction.RTL and not returning:
                self.return_to_launch()
        self._outside_fence = self._fence.first_violation(end, end) is not None


@dataclass(frozen=True)
class MissionClock:
    """The firmware's time for each leg of the mission being flown, by the item it ends at,
    and the flight model that gave them (the vehicle's own parameters, the mission's speed)."""

    model: FlightModel
    leg_s: dict[int, float]

    @classmethod
    def of(cls, flight: Flight, items: list[MissionItem]) -> MissionClock:
        """Time the mission's remaining ``items`` from where the vehicle is."""
        speeds = [i.param2 for i in items if i.command == MAV.MAV_CMD_DO_CHANGE_SPEED
                  and i.param2 > 0]
        model = FlightModel(flight.config.flavour.value, speeds[0] if speeds else
                            flight.body.speed, flight.parameters())
        points: list[tuple[float, float]] = [(flight.body.x, flight.body.y)]
        legs_to: list[int] = []
        for item in items:
            if item.command == MAV.MAV_CMD_NAV_TAKEOFF and not (
                    (item.x or item.y) and flight.config.flavour is Flavour.PX4):
                continue
            if item.command in POSITIONAL_COMMANDS and not is_ardupilot_home(item):
                points.append(flight.local(item))
                legs_to.append(item.seq)
        end = {MAV.MAV_CMD_NAV_LAND: "land", MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH: "rtl"}.get(
            items[-1].command if items else -1, "loiter")
        if end == "rtl":
            points.append((0.0, 0.0))
        legs = model.sortie_legs(np.array(points, float), end)
        return cls(model, dict(zip(legs_to, map(float, legs), strict=False)))


#: Slowest ground speed the mock keeps along a leg, however strong the wind (m/s).
MIN_GROUND_SPEED = 0.5


def ground_speed_limit(wind: tuple[float, float], ux: float, uy: float,
                       max_airspeed: float) -> float:
    """The fastest ground speed along the unit direction (ux, uy) (x east, y north) in
    ``wind`` (m/s, degrees it blows from) at ``max_airspeed``: the air velocity is the
    ground velocity minus the wind's, and its length may not exceed ``max_airspeed``."""
    speed, from_deg = wind
    wx = -speed * math.sin(math.radians(from_deg))
    wy = -speed * math.cos(math.radians(from_deg))
    along = ux * wx + uy * wy
    across_sq = wx * wx + wy * wy - along * along
    if across_sq >= max_airspeed**2:
        return MIN_GROUND_SPEED
    return max(MIN_GROUND_SPEED, along + math.sqrt(max_airspeed**2 - across_sq))
