"""How long PX4 and ArduPilot take to fly a sortie: a model each firmware's SITL confirms.

A mission is not flown at its cruise speed. Both autopilots slow down for every corner and
accelerate out of it, at rates their parameters set, and a chaotic patrol is mostly short
legs and sharp corners. This module turns a waypoint polyline into seconds, per firmware:

* **ArduPilot Copter** (AC_WPNav with S-curves, libraries/AP_Math/SCurve.cpp). Every leg is
  an S-curve from rest to rest: jerk ``WPNAV_JERK``, acceleration ``WPNAV_ACCEL``, speed the
  mission's. At a waypoint the next leg starts while this one decelerates
  (``SCurve::advance_target_along_track``, "fast waypoint"): the overlap is the longest for
  which, at the turn's mid point, the blended position stays within ``WPNAV_RADIUS`` of the
  corner, the blended speed below the cruise speed and the blended acceleration below
  ``WPNAV_ACCEL_C`` (0: twice ``WPNAV_ACCEL``). A leg's time is its S-curve minus half of
  each overlap; nothing is fitted but a constant per waypoint.
* **PX4** (FlightTaskAuto and PositionSmoothing, src/lib/motion_planning). The vehicle
  switches to the next waypoint within ``NAV_ACC_RAD`` of the current one, passing it at
  ``sqrt(MPC_XY_TRAJ_P * MPC_ACC_HOR * NAV_ACC_RAD * tan(alpha / 2))`` for an inner angle
  alpha (TrajectoryConstraints.hpp, computeMaxSpeedInWaypoint). It accelerates out with
  ``MPC_ACC_HOR`` and ``MPC_JERK_AUTO`` and brakes along PX4's braking curve
  (TrajMath.hpp, computeMaxSpeedFromDistance), which reaches the corner speed early and
  so costs more than a plain deceleration. Three terms are fitted to PX4 SITL: the turn
  itself (the vehicle turns its heading to the new leg at about ``MPC_YAWRAUTO_MAX`` while
  it re-aims), a constant per waypoint, and the velocity loop's lag behind the trajectory
  on long legs.
* **Vertical phases** follow each firmware's take-off and landing logic: PX4 climbs at
  ``MPC_TKO_SPEED`` below ``MPC_LAND_ALT1`` and at ``MPC_Z_V_AUTO_UP`` above, descends at
  ``MPC_Z_V_AUTO_DN`` down to ``MPC_LAND_ALT1`` and at ``MPC_LAND_SPEED`` below it;
  ArduPilot climbs at ``WPNAV_SPEED_UP`` and lands at ``WPNAV_SPEED_DN`` (or
  ``LAND_SPEED_HIGH``) down to ``LAND_ALT_LOW``, then at ``LAND_SPEED``. Each adds a
  constant for spool-up, landing detection and disarming, measured in SITL.

**Wind** (ArduPilot only). Both firmwares hold the mission's ground speed where they can, so
wind does not slow a leg until the airspeed it needs, the ground velocity minus the wind's,
exceeds what the airframe reaches at its lean limit: then the leg is flown at the fastest
ground speed that limit allows (upwind, or across a strong wind): that top airspeed is the
one constant, fitted on ArduCopter SITL in a turbulent west wind. PX4 v1.15's SIH simulator
has no wind, so there is nothing to fit a PX4 wind model on, and PX4 keeps the calm-air
model.

The leg before a landing or an RTL ends at rest (neither firmware blends a waypoint into a
landing), and so does the first leg's start after take-off. The fitted constants were
measured on PX4 v1.15 SIH and ArduCopter 4.7-dev SITL with default parameters
(docs/flight-model.md); a real airframe's tuning changes them a little, which is why a sortie
is sized with a reserve on top of this estimate (``--endurance-min`` is after the reserve).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

FIRMWARES = ("px4", "ardupilot")
_BISECTIONS = 26
#: The turn "angle" at a leg end where the vehicle is at rest (take-off, landing), not at a
#: corner. A reversal (180 degrees) is a corner: the vehicle turns about there.
REST = math.nan
#: Passes that carry each PX4 leg's exit speed into the next (short legs cannot reach the
#: corner speed the next one would start from).
_CHAIN_PASSES = 3


@dataclass(frozen=True)
class FirmwareParameter:
    """One parameter the flight model or the pre-flight check reads: its default in the
    firmware's own unit, the factor that turns that unit into SI, and what it does here."""

    name: str
    default: float
    si_per_unit: float
    unit: str
    role: str


def _table(*entries: FirmwareParameter) -> dict[str, FirmwareParameter]:
    return {entry.name: entry for entry in entries}


P = FirmwareParameter
#: PX4 v1.15 multicopter defaults (the *_params.c files; NAV_ACC_RAD and RTL_RETURN_ALT
#: from ROMFS rc.mc_defaults).
PX4_PARAMETERS = _table(
    P("MPC_XY_VEL_MAX", 12.0, 1.0, "m/s", "ceiling on the mission's cruise speed"),
    P("MPC_XY_CRUISE", 5.0, 1.0, "m/s", "speed of legs flown before DO_CHANGE_SPEED and of RTL"),
    P("MPC_ACC_HOR", 3.0, 1.0, "m/s2", "acceleration out of and into corners"),
    P("MPC_JERK_AUTO", 4.0, 1.0, "m/s3", "jerk of those accelerations"),
    P("MPC_XY_TRAJ_P", 0.5, 1.0, "", "share of MPC_ACC_HOR used in a corner"),
    P("NAV_ACC_RAD", 2.0, 1.0, "m", "distance at which a waypoint counts as reached"),
    P("MPC_YAWRAUTO_MAX", 45.0, 1.0, "deg/s", "heading rate while turning onto a new leg"),
    P("MPC_TKO_SPEED", 1.5, 1.0, "m/s", "climb rate below MPC_LAND_ALT1"),
    P("MPC_TKO_RAMP_T", 3.0, 1.0, "s", "take-off thrust ramp"),
    P("MPC_Z_V_AUTO_UP", 3.0, 1.0, "m/s", "climb rate above MPC_LAND_ALT1"),
    P("MPC_Z_V_AUTO_DN", 1.5, 1.0, "m/s", "descent rate above MPC_LAND_ALT1"),
    P("MPC_LAND_ALT1", 10.0, 1.0, "m", "altitude below which take-off and landing slow down"),
    P("MPC_LAND_SPEED", 0.7, 1.0, "m/s", "final descent rate of a landing"),
    P("RTL_RETURN_ALT", 30.0, 1.0, "m", "altitude an RTL climbs to before flying home"),
    P("RTL_DESCEND_ALT", 10.0, 1.0, "m", "altitude an RTL descends to above home"),
    P("MIS_DIST_1WP", 900.0, 1.0, "m", "largest distance from home to the first waypoint"),
    P("GF_ACTION", 2.0, 1.0, "", "what a geofence breach does (0 none)"),
    P("GF_MAX_HOR_DIST", 0.0, 1.0, "m", "horizontal distance limit from home (0 off)"),
    P("GF_MAX_VER_DIST", 0.0, 1.0, "m", "altitude limit above home (0 off)"),
    P("GF_PREDICT", 0.0, 1.0, "", "predictive geofence on the braking distance (0 off)"),
)
#: ArduCopter 4.7 defaults (AC_WPNav.cpp, AC_Fence.cpp, ArduCopter/config.h, Parameters.cpp).
ARDUPILOT_PARAMETERS = _table(
    P("WPNAV_SPEED", 1000.0, 0.01, "cm/s", "speed of legs flown before DO_CHANGE_SPEED and of RTL"),
    P("WPNAV_ACCEL", 250.0, 0.01, "cm/s2", "acceleration of each leg's S-curve"),
    P("WPNAV_ACCEL_C", 0.0, 0.01, "cm/s2", "corner acceleration (0: twice WPNAV_ACCEL)"),
    P("WPNAV_JERK", 1.0, 1.0, "m/s3", "jerk of each leg's S-curve"),
    P("WPNAV_RADIUS", 200.0, 0.01, "cm", "how far from a waypoint a corner may be blended"),
    P("WPNAV_SPEED_UP", 250.0, 0.01, "cm/s", "climb rate"),
    P("WPNAV_SPEED_DN", 150.0, 0.01, "cm/s", "descent rate above LAND_ALT_LOW"),
    P("WPNAV_ACCEL_Z", 100.0, 0.01, "cm/s2", "vertical acceleration"),
    P("LAND_SPEED", 50.0, 0.01, "cm/s", "final descent rate of a landing"),
    P("LAND_SPEED_HIGH", 0.0, 0.01, "cm/s", "descent rate above LAND_ALT_LOW (0: WPNAV_SPEED_DN)"),
    P("LAND_ALT_LOW", 1000.0, 0.01, "cm", "altitude below which a landing slows to LAND_SPEED"),
    P("RTL_ALT", 1500.0, 0.01, "cm", "altitude an RTL climbs to before flying home"),
    P("RTL_SPEED", 0.0, 0.01, "cm/s", "RTL speed (0: WPNAV_SPEED)"),
    P("RTL_LOIT_TIME", 5000.0, 0.001, "ms", "hover above home before an RTL lands"),
    P("FENCE_ENABLE", 0.0, 1.0, "", "whether the fence is enforced"),
    P("FENCE_TYPE", 7.0, 1.0, "", "fences in force: 1 max altitude, 2 circle, 4 polygon"),
    P("FENCE_RADIUS", 300.0, 1.0, "m", "circle fence radius around home"),
    P("FENCE_ALT_MAX", 100.0, 1.0, "m", "altitude fence"),
    P("FENCE_MARGIN", 2.0, 1.0, "m", "distance the vehicle keeps from a fence"),
)
del P
FIRMWARE_PARAMETERS: dict[str, dict[str, FirmwareParameter]] = {
    "px4": PX4_PARAMETERS, "ardupilot": ARDUPILOT_PARAMETERS,
}

# Constants measured in SITL (PX4 v1.15 SIH, ArduCopter 4.7-dev, default parameters, at 5
# and 8 m/s; the fit is ``python bench/sitl_flights.py --fit``). PX4: on top of the
# trajectory's own time, with s = cruise speed / PX4_FIT_SPEED_M_S, every leg that starts
# at a corner costs PX4_CORNER_S + PX4_CORNER_FAST_S * s (at speed the vehicle rounds the
# corner, shorter than the planned one), the turn there PX4_TURN_S_PER_DEG * s per degree
# (at MPC_YAWRAUTO_MAX = 45 deg/s), and a leg with t seconds at cruise PX4_LAG_S * s *
# (1 - exp(-(t - PX4_LAG_AFTER_S) / PX4_LAG_TAU_S)) for the velocity loop catching up with
# the trajectory (its P/I time constant). Towards low speeds the fitted terms tend to a
# small positive cost per corner, never to a gain.
PX4_FIT_SPEED_M_S = 8.0
PX4_CORNER_S = 0.987
PX4_CORNER_FAST_S = -1.486
PX4_TURN_S_PER_DEG = 0.022
PX4_LAG_S = 1.297
PX4_LAG_TAU_S = 4.5
PX4_LAG_AFTER_S = 3.0
ARDUPILOT_WAYPOINT_S = 0.35
# Arming and spool-up before the climb, and landing detection plus disarming after touchdown.
PX4_TAKEOFF_EXTRA_S = 3.8
PX4_TOUCHDOWN_S = 5.4
ARDUPILOT_TAKEOFF_EXTRA_S = 3.0
ARDUPILOT_TOUCHDOWN_S = 3.3
# Wind, fitted on ArduCopter SITL (frame +, default ANGLE_MAX) in a turbulent west wind
# (``python bench/sitl_flights.py --fit-wind``): the fastest airspeed it holds a leg at, close
# to the airframe's calm-air top speed (10.3 m/s). A cost per waypoint for the wind was fitted
# too and came out at nothing, so the model has none.
ARDUPILOT_AIRSPEED_MAX_M_S = 10.25
#: The height a wind forecast is given for unless said otherwise (``--wind``), m above
#: ground. Below it the wind weakens as the square root of the height, as in ArduPilot's
#: simulator (SIM_WIND_T 0, SIM_WIND_T_ALT 60), the one wind the model is checked in; above
#: it the wind is taken as at that height. Over open flat land the real wind weakens less
#: towards the ground (a 1/7 power law: 7.5 m/s at 40 m for 8 m/s at 60 m, not 6.5), so
#: there a wind measured or forecast at the flight altitude is the better input.
WIND_REFERENCE_M = 60.0
_SLOWEST_M_S = 0.5


def _wind_profile(height_m: float) -> float:
    """The wind at ``height_m`` as a share of the wind at :data:`WIND_REFERENCE_M`."""
    return math.sqrt(min(max(height_m, 1.0), WIND_REFERENCE_M) / WIND_REFERENCE_M)


@dataclass(frozen=True)
class Wind:
    """A wind forecast: its speed at ``height_m`` above ground and the direction it blows
    from, in degrees clockwise from north (270: a west wind, blowing towards the east)."""

    speed_m_s: float
    from_deg: float
    height_m: float = WIND_REFERENCE_M

    def __post_init__(self) -> None:
        if not (math.isfinite(self.speed_m_s) and self.speed_m_s >= 0):
            raise ValueError(f"wind speed {self.speed_m_s} m/s: must be 0 or more")
        if not math.isfinite(self.from_deg):
            raise ValueError(f"wind direction {self.from_deg}: must be a number of degrees")
        if not (math.isfinite(self.height_m) and self.height_m > 0):
            raise ValueError(f"wind height {self.height_m} m: must be above the ground")

    def speed_at(self, altitude_m: float) -> float:
        """The wind speed at ``altitude_m`` above ground (:data:`WIND_REFERENCE_M`'s
        profile through the given speed at its height)."""
        return self.speed_m_s * _wind_profile(altitude_m) / _wind_profile(self.height_m)

    def velocity_at(self, altitude_m: float, frame_deg: float = 0.0) -> tuple[float, float]:
        """The air's velocity at ``altitude_m`` in a local frame whose x axis points
        ``frame_deg`` counter-clockwise from east (0: x east, y north)."""
        speed, towards = self.speed_at(altitude_m), math.radians(self.from_deg + 180.0)
        east, north = speed * math.sin(towards), speed * math.cos(towards)
        c, s = math.cos(math.radians(frame_deg)), math.sin(math.radians(frame_deg))
        return east * c + north * s, -east * s + north * c

    def text(self) -> str:
        """How the wind is written on the command line: SPEED@FROM_DEG[@HEIGHT_M]."""
        height = "" if self.height_m == WIND_REFERENCE_M else f"@{self.height_m:g}"
        return f"{self.speed_m_s:g}@{self.from_deg % 360:g}{height}"


@dataclass(frozen=True)
class SortieTime:
    """Seconds in each phase of one sortie, from arming to disarming."""

    takeoff_s: float
    legs_s: float
    landing_s: float

    @property
    def total_s(self) -> float:
        """From arming to disarming."""
        return self.takeoff_s + self.legs_s + self.landing_s


def _turn_deg(heading_change: np.ndarray) -> np.ndarray:
    """A heading change in radians as a turn of 0 to 180 degrees, whichever way round."""
    return np.degrees(np.abs((heading_change + np.pi) % (2 * np.pi) - np.pi))


def turn_angles(points: np.ndarray) -> np.ndarray:
    """Heading change at each inner vertex of a polyline, in degrees (0 straight on, 180 a
    reversal); a zero-length leg counts as a reversal, since the vehicle stops there."""
    delta = np.diff(np.asarray(points, float).reshape(-1, 2), axis=0)
    lengths = np.hypot(delta[:, 0], delta[:, 1])
    angle = _turn_deg(np.diff(np.arctan2(delta[:, 1], delta[:, 0])))
    stopped = (lengths[:-1] < 1e-9) | (lengths[1:] < 1e-9)
    return np.where(stopped, 180.0, angle)


def polyline_legs(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each leg of a polyline flown from rest to rest: its length and the turns at its
    start and end (:data:`REST` at the polyline's two ends)."""
    points = np.asarray(points, float).reshape(-1, 2)
    lengths = np.hypot(*np.diff(points, axis=0).T)
    turns = turn_angles(points)
    return lengths, np.concatenate([[REST], turns]), np.concatenate([turns, [REST]])


def _ramp_s(delta_v: np.ndarray, accel: float, jerk: float) -> np.ndarray:
    """Time of a jerk-limited speed change of ``delta_v`` (trapezoidal acceleration)."""
    dv = np.maximum(delta_v, 0.0)
    return np.where(dv >= accel * accel / jerk, dv / accel + accel / jerk,
                    2.0 * np.sqrt(dv / jerk))


def _largest_not_over(over: Callable[[np.ndarray], np.ndarray], low: np.ndarray,
                      high: np.ndarray) -> np.ndarray:
    """Per element, the largest value in [low, high] for which ``over`` (monotone: False
    then True) is still False, by :data:`_BISECTIONS` halvings; ``low`` where none is."""
    for _ in range(_BISECTIONS):
        middle = (low + high) / 2.0
        past = over(middle)
        low, high = np.where(past, low, middle), np.where(past, middle, high)
    return low


@dataclass(frozen=True)
class FlightModel:
    """The flight time of one firmware at one planned speed, with the vehicle's parameters.

    ``params`` holds parameter values in the firmware's own units; any it does not name
    keep their defaults (:data:`FIRMWARE_PARAMETERS`). ``wind_m_s`` is the air's velocity at
    the flight altitude in the frame of the points the model is given
    (:meth:`Wind.velocity_at`); only the ArduPilot model uses it (see the module's notes).
    """

    firmware: str
    speed_m_s: float
    params: Mapping[str, float] = field(default_factory=dict)
    wind_m_s: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        if self.firmware not in FIRMWARES:
            raise ValueError(f"firmware {self.firmware!r}: expected one of {FIRMWARES}")
        if not (math.isfinite(self.speed_m_s) and self.speed_m_s > 0):
            raise ValueError(f"speed {self.speed_m_s} m/s: must be a positive number")

    def value(self, name: str) -> float:
        """A parameter in SI units (m, m/s, s, ...), the vehicle's or the default."""
        entry = FIRMWARE_PARAMETERS[self.firmware][name]
        return float(self.params.get(name, entry.default)) * entry.si_per_unit

    @cached_property
    def cruise_m_s(self) -> float:
        """The speed the legs are flown at: the planned one, capped by PX4's
        MPC_XY_VEL_MAX (ArduPilot applies DO_CHANGE_SPEED as given)."""
        if self.firmware == "px4":
            return min(self.speed_m_s, self.value("MPC_XY_VEL_MAX"))
        return self.speed_m_s

    @cached_property
    def windy(self) -> bool:
        """Whether the legs are timed in wind (ArduPilot with a wind given)."""
        return self.firmware == "ardupilot" and math.hypot(*self.wind_m_s) > 0.0

    def ground_speeds(self, delta: np.ndarray) -> np.ndarray:
        """The ground speed each leg (direction ``delta``, rows of dx, dy) is flown at: the
        cruise speed, or in wind the fastest the airframe's top airspeed allows along it."""
        delta = np.asarray(delta, float).reshape(-1, 2)
        cruise = np.full(len(delta), self.cruise_m_s)
        if not self.windy:
            return cruise
        length = np.maximum(np.hypot(delta[:, 0], delta[:, 1]), 1e-9)
        wx, wy = self.wind_m_s
        along = (delta[:, 0] * wx + delta[:, 1] * wy) / length
        across = (delta[:, 0] * wy - delta[:, 1] * wx) / length
        air = ARDUPILOT_AIRSPEED_MAX_M_S
        reachable = along + np.sqrt(np.maximum(air * air - across * across, 0.0))
        return np.clip(reachable, _SLOWEST_M_S, cruise)

    @cached_property
    def acceptance_radius_m(self) -> float:
        """How far from a waypoint the vehicle turns for the next one."""
        return self.value("NAV_ACC_RAD" if self.firmware == "px4" else "WPNAV_RADIUS")

    # -- horizontal legs ---------------------------------------------------------------

    def leg_times(self, points: np.ndarray) -> np.ndarray:
        """Seconds of each leg of a waypoint polyline flown at rest at both ends."""
        points = np.asarray(points, float).reshape(-1, 2)
        if len(points) < 2:
            return np.zeros(0)
        return self._legs(*polyline_legs(points), np.diff(points, axis=0), chained=True)

    def candidate_times(self, start: tuple[float, float], previous: tuple[float, float] | None,
                        ends: np.ndarray) -> np.ndarray:
        """Seconds from ``start`` to each of ``ends`` after arriving from ``previous``
        (None: from rest). The corner at ``start`` is charged to the new leg; the one at
        its end, which the next choice decides, is taken as a right angle."""
        ends = np.asarray(ends, float).reshape(-1, 2)
        delta = ends - np.asarray(start, float)
        lengths = np.hypot(delta[:, 0], delta[:, 1])
        if previous is None or math.dist(previous, start) < 1e-9:
            turn = np.full(len(ends), REST)
        else:
            incoming = math.atan2(start[1] - previous[1], start[0] - previous[0])
            outgoing = np.arctan2(delta[:, 1], delta[:, 0])
            turn = _turn_deg(outgoing - incoming)
            turn = np.where(lengths < 1e-9, 180.0, turn)
        return self._legs(lengths, turn, np.full(len(ends), 90.0), delta)

    def _legs(self, lengths: np.ndarray, start_turn: np.ndarray, end_turn: np.ndarray,
              delta: np.ndarray, chained: bool = False) -> np.ndarray:
        """Leg times; ``start_turn``/``end_turn`` are the heading changes at either end
        (:data:`REST` where the vehicle is at rest), ``delta`` each leg's (dx, dy);
        ``chained`` for consecutive legs."""
        if self.firmware == "px4":
            return self._px4_legs(lengths, start_turn, end_turn, chained)
        return self._ardupilot_legs(lengths, start_turn, end_turn, chained,
                                    self.ground_speeds(delta))

    def _px4_corner_speed(self, turn_deg: np.ndarray) -> np.ndarray:
        """PX4's speed through a corner (computeMaxSpeedInWaypoint), 0 for a reversal."""
        alpha = np.clip(np.pi - np.radians(turn_deg), 0.0, np.pi - 1e-6)
        accel = self.value("MPC_XY_TRAJ_P") * self.value("MPC_ACC_HOR")
        return np.minimum(self.cruise_m_s,
                          np.sqrt(accel * self.acceptance_radius_m * np.tan(alpha / 2.0)))

    def _px4_legs(self, lengths: np.ndarray, start_turn: np.ndarray, end_turn: np.ndarray,
                  chained: bool = False) -> np.ndarray:
        base, corner, fast, turn, lag = self.px4_terms(lengths, start_turn, end_turn, chained)
        return (base + PX4_CORNER_S * corner + PX4_CORNER_FAST_S * fast
                + PX4_TURN_S_PER_DEG * turn + PX4_LAG_S * lag)

    def px4_terms(self, lengths: np.ndarray, start_turn: np.ndarray, end_turn: np.ndarray,
                  chained: bool = True) -> tuple[np.ndarray, ...]:
        """PX4 leg times without the fitted terms, and the fitted terms' factors: 1 for a
        leg that starts at a corner; then, in proportion to the cruise speed (from
        PX4_FIT_SPEED_M_S), the same, the turn there (degrees, scaled to MPC_YAWRAUTO_MAX =
        45) and the share of the velocity loop's lag the leg sees. Consecutive legs
        (``chained``) pass on the speed each really reached: a short leg may end below the
        next corner's speed."""
        exit_speed = None
        for _ in range(_CHAIN_PASSES if chained and len(lengths) > 1 else 1):
            cap = None if exit_speed is None else np.concatenate([[0.0], exit_speed[:-1]])
            terms, exit_speed = self._px4_profile(lengths, start_turn, end_turn, cap)
        return terms

    def _px4_profile(self, lengths: np.ndarray, start_turn: np.ndarray, end_turn: np.ndarray,
                     entry_cap: np.ndarray | None):
        """One pass over the legs: the trajectory accelerates from the speed left after
        the last corner (at most ``entry_cap``), cruises, and brakes along the braking
        curve to the switch point NAV_ACC_RAD before the next corner. Returns the terms
        of :meth:`px4_terms` and each leg's speed at its switch point."""
        v_max, accel, jerk = self.cruise_m_s, self.value("MPC_ACC_HOR"), self.value("MPC_JERK_AUTO")
        radius = self.acceptance_radius_m
        b = 4.0 * accel * accel / jerk  # braking curve: v^2 + b v = 2 a d + c^2
        at_corner = ~np.isnan(start_turn)
        start = np.nan_to_num(start_turn, nan=180.0)
        end = np.nan_to_num(end_turn, nan=180.0)

        def curve_speed(distance: np.ndarray, corner: np.ndarray) -> np.ndarray:
            root = np.sqrt(b * b + 8.0 * accel * np.maximum(distance, 0.0) + 4.0 * corner**2)
            return np.maximum(corner, 0.5 * (root - b))

        corner_out = self._px4_corner_speed(end)
        # Speed when the previous waypoint was switched, carried into the new direction.
        carried = curve_speed(np.full_like(lengths, radius), self._px4_corner_speed(start))
        if entry_cap is not None:
            carried = np.minimum(carried, entry_cap)
        entry = np.where(at_corner, np.minimum(carried, v_max) * np.maximum(
            np.cos(np.radians(start)), 0.0), 0.0)
        # The switch came NAV_ACC_RAD before the previous waypoint: that much of the corner
        # is cut (law of cosines), and this leg ends as far before its own end waypoint (a
        # stop too counts as reached there).
        from_switch = np.where(at_corner, np.sqrt(np.maximum(
            lengths**2 + radius**2 + 2.0 * lengths * radius * np.cos(np.radians(start)), 0.0)),
            lengths)
        stop = np.full_like(lengths, radius)
        travel = np.maximum(from_switch - stop, 0.0)

        # The braking curve is clipped below at the corner speed, so the switch speed is
        # v_switch = max(corner, curve at NAV_ACC_RAD); braking starts where the curve meets
        # the leg's peak, and if the curve reaches the corner speed before the switch point,
        # the rest is flown at that speed.
        switch = np.minimum(curve_speed(stop, corner_out), v_max)
        unclipped_m = np.maximum(b * switch / (2.0 * accel) + (switch**2 - corner_out**2)
                                 / (2.0 * accel) - stop, 0.0)

        def needed(peak: np.ndarray, first: np.ndarray, out: np.ndarray, brake_at: np.ndarray,
                   stop_m: np.ndarray) -> np.ndarray:
            """Distance to reach ``peak`` from ``first`` and brake from it to ``out``
            (the braking curve from ``brake_at`` on) ``stop_m`` before the waypoint."""
            reach = (peak * peak + b * peak - out**2) / (2.0 * accel) - stop_m
            braking = np.where(peak > brake_at, np.maximum(reach, 0.0), 0.0)
            return (first + peak) / 2.0 * _ramp_s(peak - first, accel, jerk) + braking

        legs = (entry, corner_out, switch, stop)
        high = np.full_like(entry, v_max)
        reaches = needed(high, *legs) <= travel
        # Only the legs too short for the cruise speed need their peak searched for.
        short = np.flatnonzero(~reaches)
        low = entry.copy()
        if len(short):  # the search costs its halvings even over no legs
            some, travel_some = tuple(x[short] for x in legs), travel[short]
            low[short] = _largest_not_over(lambda v: needed(v, *some) > travel_some,
                                           entry[short], high[short])
        peak = np.maximum(np.where(reaches, v_max, low), 1e-3)
        final = np.clip(switch, 1e-3, peak)
        braking = np.where(peak > final, (peak - final) / accel + b / (2.0 * accel)
                           * np.log(peak / final) + np.where(peak > switch, unclipped_m, 0.0)
                           / final, 0.0)
        cruising = np.maximum(travel - needed(peak, *legs), 0.0) / peak
        base = _ramp_s(peak - entry, accel, jerk) + cruising + braking
        lag = 1.0 - np.exp(-np.maximum(cruising - PX4_LAG_AFTER_S, 0.0) / PX4_LAG_TAU_S)
        turn = np.where(at_corner, start * 45.0 / self.value("MPC_YAWRAUTO_MAX"), 0.0)
        corner = at_corner.astype(float)
        scale = v_max / PX4_FIT_SPEED_M_S
        return (base, corner, corner * scale, turn * scale, lag * scale), final

    def _ardupilot_legs(self, lengths: np.ndarray, start_turn: np.ndarray,
                        end_turn: np.ndarray, chained: bool, v_max: np.ndarray) -> np.ndarray:
        """Each leg's rest-to-rest S-curve up to its ground speed ``v_max``, minus half the
        blend at each end. A blend lasts at most the shorter of the two legs' ramps: known
        for consecutive legs (``chained``), else the leg is taken to match its neighbours."""
        accel, jerk = self.value("WPNAV_ACCEL"), self.value("WPNAV_JERK")
        full_s = _ramp_s(v_max, accel, jerk)
        full_m = v_max * full_s / 2.0
        low = _largest_not_over(  # peak speed of legs too short to reach the cruise
            lambda v: v * _ramp_s(v, accel, jerk) > lengths, np.zeros_like(lengths), v_max)
        short = lengths < 2.0 * full_m
        ramp_s = np.where(short, _ramp_s(low, accel, jerk), full_s)
        rest_to_rest = np.where(short, 2.0 * ramp_s, lengths / v_max + full_s)
        if chained:
            shared = np.minimum(ramp_s[:-1], ramp_s[1:])
            blend = self._ardupilot_blend(end_turn[:-1], shared,
                                          np.minimum(v_max[:-1], v_max[1:]))
            start_blend = np.concatenate([[0.0], blend])
            end_blend = np.concatenate([blend, [0.0]])
        else:
            start_blend = self._ardupilot_blend(start_turn, ramp_s, v_max)
            end_blend = self._ardupilot_blend(end_turn, ramp_s, v_max)
        return rest_to_rest - (start_blend + end_blend) / 2.0 + ARDUPILOT_WAYPOINT_S * (
            ~np.isnan(start_turn))

    def _ardupilot_blend(self, turn_deg: np.ndarray, longest: np.ndarray,
                         v_max: np.ndarray) -> np.ndarray:
        """The overlap of two legs at a corner (SCurve::advance_target_along_track): the
        longest tau for which, tau / 2 into the blend, the two legs' summed position offset
        stays within WPNAV_RADIUS, their summed speed below the cruise speed and their
        summed acceleration below WPNAV_ACCEL_C, for legs flown at ``v_max``. 0 at rest
        (:data:`REST`)."""
        accel, jerk = self.value("WPNAV_ACCEL"), self.value("WPNAV_JERK")
        corner_accel = self.value("WPNAV_ACCEL_C") or 2.0 * accel
        half = np.radians(turn_deg) / 2.0
        sin_h, cos_h = np.sin(half), np.cos(half)
        ramp_up = accel / jerk

        def fits(tau: np.ndarray) -> np.ndarray:
            t = tau / 2.0
            on_ramp = t <= ramp_up
            dist = np.where(on_ramp, jerk * t**3 / 6.0, jerk * ramp_up**3 / 6.0
                            + jerk * ramp_up**2 / 2.0 * (t - ramp_up)
                            + accel * (t - ramp_up) ** 2 / 2.0)
            speed = np.where(on_ramp, jerk * t**2 / 2.0,
                             jerk * ramp_up**2 / 2.0 + accel * (t - ramp_up))
            acc = np.where(on_ramp, jerk * t, accel)
            return ((2.0 * dist * sin_h < self.acceptance_radius_m)
                    & (2.0 * speed * cos_h < v_max)
                    & (2.0 * acc * sin_h < corner_accel))

        low = _largest_not_over(lambda tau: ~fits(tau), np.zeros_like(longest), longest)
        return np.where(np.isnan(turn_deg), 0.0, np.where(fits(longest), longest, low))

    # -- vertical phases and whole sorties -----------------------------------------------

    def takeoff_s(self, altitude_m: float) -> float:
        """From arming to reaching ``altitude_m`` above home."""
        if self.firmware == "px4":
            low = min(altitude_m, self.value("MPC_LAND_ALT1"))
            up = self.value("MPC_Z_V_AUTO_UP")
            return (PX4_TAKEOFF_EXTRA_S + self.value("MPC_TKO_RAMP_T") + low
                    / self.value("MPC_TKO_SPEED") + max(altitude_m - low, 0.0) / up
                    + up / self.value("MPC_ACC_HOR"))
        up = self.value("WPNAV_SPEED_UP")
        return ARDUPILOT_TAKEOFF_EXTRA_S + altitude_m / up + up / self.value("WPNAV_ACCEL_Z")

    def landing_s(self, altitude_m: float) -> float:
        """From hovering at ``altitude_m`` above the landing point to disarmed."""
        if self.firmware == "px4":
            slow = min(altitude_m, self.value("MPC_LAND_ALT1"))
            return (max(altitude_m - slow, 0.0) / self.value("MPC_Z_V_AUTO_DN")
                    + slow / self.value("MPC_LAND_SPEED") + PX4_TOUCHDOWN_S)
        slow = min(altitude_m, self.value("LAND_ALT_LOW"))
        fast = self.value("LAND_SPEED_HIGH") or self.value("WPNAV_SPEED_DN")
        return (max(altitude_m - slow, 0.0) / fast + slow / self.value("LAND_SPEED")
                + ARDUPILOT_TOUCHDOWN_S)

    def return_altitude_m(self, altitude_m: float) -> float:
        """The altitude an RTL from ``altitude_m`` flies home at (it climbs, never descends)."""
        name = "RTL_RETURN_ALT" if self.firmware == "px4" else "RTL_ALT"
        return max(altitude_m, self.value(name))

    @cached_property
    def climb_rate_m_s(self) -> float:
        """The climb rate of automatic flight above the take-off's slow first metres."""
        return self.value("MPC_Z_V_AUTO_UP" if self.firmware == "px4" else "WPNAV_SPEED_UP")

    def rtl_s(self, distance_m: float, altitude_m: float,
              heading: tuple[float, float] = (1.0, 0.0)) -> float:
        """An RTL from ``distance_m`` away at ``altitude_m``, home lying along ``heading``
        (a direction in the model's frame, for the wind): climb, fly home, land."""
        top = self.return_altitude_m(altitude_m)
        climb = (top - altitude_m) / self.climb_rate_m_s
        home = FlightModel(self.firmware, self.rtl_speed_m_s, self.params, self.wind_m_s)
        unit = np.asarray(heading, float) / max(math.hypot(*heading), 1e-9)
        leg = float(home.leg_times(np.array([[0.0, 0.0], distance_m * unit])).sum())
        if self.firmware == "px4":
            low = min(top, self.value("RTL_DESCEND_ALT"))
            descent = (top - low) / self.value("MPC_Z_V_AUTO_DN")
            return climb + leg + descent + self.landing_s(low)
        return climb + leg + self.value("RTL_LOIT_TIME") + self.landing_s(top)

    @cached_property
    def rtl_speed_m_s(self) -> float:
        """The speed an RTL flies home at: PX4's MPC_XY_CRUISE, ArduPilot's RTL_SPEED
        (0: WPNAV_SPEED)."""
        if self.firmware == "px4":
            return self.value("MPC_XY_CRUISE")
        return self.value("RTL_SPEED") or self.value("WPNAV_SPEED")

    def sortie_legs(self, points: np.ndarray, end: str) -> np.ndarray:
        """Seconds of each horizontal leg of a sortie over ``points``, home first and last.

        ``land``: the vehicle stops at the last waypoint and flies to home from rest;
        ``rtl``: it stops at the last waypoint and the last leg is the RTL's (timed by
        :meth:`rtl_s`, so not here); ``loiter``: it flies on to home, the last waypoint.
        """
        points = np.asarray(points, float).reshape(-1, 2)
        if end == "loiter" or len(points) < 3:
            return self.leg_times(points)
        legs = self.leg_times(points[:-1])
        if end == "rtl":
            return legs
        return np.concatenate([legs, self.leg_times(points[-2:])])

    def sortie_time(self, points: np.ndarray, altitude_m: float, end: str) -> SortieTime:
        """A sortie over the horizontal polyline ``points``, home first and last (see
        :meth:`sortie_legs`). ``loiter`` counts the landing too, since the battery has to
        bring the vehicle down after the hold."""
        points = np.asarray(points, float).reshape(-1, 2)
        legs = float(self.sortie_legs(points, end).sum())
        if end == "rtl" and len(points) >= 3:
            way_home = points[-1] - points[-2]
            landing = self.rtl_s(float(np.hypot(*way_home)), altitude_m, tuple(way_home))
        else:
            landing = self.landing_s(altitude_m)
        return SortieTime(self.takeoff_s(altitude_m), legs, landing)
