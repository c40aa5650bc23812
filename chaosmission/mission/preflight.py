"""Pre-flight check of a vehicle's parameters against what a sortie needs from them.

A mission the vehicle accepts can still be aborted, or flown differently from the plan,
by the vehicle's own settings: a circle fence smaller than the patrol, a speed ceiling
below the planned speed, an acceptance radius that cuts corners into the margins. Each
rule here is one small function, in the manner of PX4's mission feasibility checker
(src/modules/navigator/mission_feasibility_checker.cpp): it states what the sortie needs
from one parameter, and a vehicle's value either meets it or is one :class:`ParamProblem`
naming the parameter, its value, the value needed and why. The same requirements, without
a vehicle, are what ``chaosmission show`` lists as the parameters a plan relies on.

The rules (names are each firmware's own):

* fence enforced: ArduPilot ``FENCE_ENABLE`` = 1 with the polygon bit (4) in
  ``FENCE_TYPE``; PX4 ``GF_ACTION`` not 0. An uploaded geofence the vehicle ignores is
  no safety net.
* circle fence (ArduPilot, when enabled with bit 2): ``FENCE_RADIUS`` beyond the sortie's
  farthest point from home, plus ``FENCE_MARGIN`` and the plan's tracking allowance;
  PX4 ``GF_MAX_HOR_DIST`` likewise, or 0 (off).
* altitude fence: ArduPilot ``FENCE_ALT_MAX`` (bit 1, plus ``FENCE_MARGIN``) and PX4
  ``GF_MAX_VER_DIST`` (or 0) at least the sortie's altitude.
* PX4 ``MIS_DIST_1WP``: PX4 refuses a mission whose first waypoint is farther from home
  (0 or less: off).
* speed: PX4 ``MPC_XY_VEL_MAX`` at least the planned speed (PX4 caps DO_CHANGE_SPEED by
  it); ArduPilot ignores a DO_CHANGE_SPEED below 0.2 m/s (WPNAV_WP_SPEED_MIN) and flies
  ``WPNAV_SPEED`` instead, so the planned speed must be at least that.
* return altitude: the RTL altitude (PX4 ``RTL_RETURN_ALT``, ArduPilot ``RTL_ALT``) below
  the altitude fence, since an RTL climbs there first.
* acceptance radius (PX4 ``NAV_ACC_RAD``, ArduPilot ``WPNAV_RADIUS``) within the plan's
  tracking allowance: the vehicle turns for the next waypoint that far before a corner.
* PX4 ``GF_PREDICT`` 0: the predictive geofence triggers on a braking distance, which at
  the planned speed exceeds the margins the plan keeps along the fence.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from chaosmission.core.errors import SafetyViolation
from chaosmission.core.items import MAV, MissionBundle
from chaosmission.field.projection import LocalFrame
from chaosmission.mission.build import MissionSettings
from chaosmission.mission.sortie_geojson import sortie_path
from chaosmission.planning.flight_model import (
    FIRMWARE_PARAMETERS,
    FlightModel,
    SortieTime,
    Wind,
)
from chaosmission.planning.safety import check_bundle

# ArduPilot's WPNAV_WP_SPEED_MIN (libraries/AC_WPNav/AC_WPNav.h), in m/s.
ARDUPILOT_MIN_CHANGE_SPEED_M_S = 0.2
FENCE_POLYGON_BIT = 4
FENCE_CIRCLE_BIT = 2
FENCE_ALT_MAX_BIT = 1


@dataclass(frozen=True)
class SortieNeeds:
    """What a sortie asks of the vehicle, in metres and m/s (horizontal distances from home)."""

    firmware: str
    speed_m_s: float
    altitude_m: float
    farthest_m: float
    first_waypoint_m: float
    tracking_allowance_m: float


@dataclass(frozen=True)
class ParamProblem:
    """One parameter that does not meet what the sortie needs, and the value that would."""

    name: str
    value: float
    needed: str
    why: str
    fix: float

    def line(self) -> str:
        """The one-line message for the operator."""
        return f"parameter {self.name} is {self.value:g}; needs {self.needed}: {self.why}"


@dataclass(frozen=True)
class Requirement:
    """What one rule asks of one parameter: a test on its value, the text of what is
    needed, why, and the value ``--set-params`` writes when the test fails."""

    name: str
    needed: str
    why: str
    fix: Callable[[float], float]
    ok: Callable[[float], bool]

    def problem(self, value: float) -> ParamProblem | None:
        """The problem ``value`` is, or None when it meets the requirement."""
        if self.ok(value):
            return None
        return ParamProblem(self.name, value, self.needed, self.why, self.fix(value))


Rule = Callable[[SortieNeeds, Callable[[str], float]], Iterable[Requirement]]


def _at_least(name: str, limit: float, why: str, unit: str, scale: float,
              zero_is_off: bool = False) -> Requirement:
    """``name`` (in its own unit, ``scale`` units per SI unit) must be >= ``limit`` (SI)."""
    needed_value = math.ceil(limit * scale * 100.0) / 100.0
    needed = f">= {needed_value:g} {unit}".rstrip() + (" (or 0, off)" if zero_is_off else "")
    return Requirement(
        name, needed, why, fix=lambda _v: needed_value,
        ok=lambda v: (zero_is_off and v <= 0) or v / scale >= limit - 1e-9)


def _fence_enforced(needs: SortieNeeds, get: Callable[[str], float]) -> Iterable[Requirement]:
    why = "the uploaded geofence is not enforced otherwise"
    if needs.firmware == "ardupilot":
        yield Requirement("FENCE_ENABLE", "1", why, fix=lambda _v: 1.0, ok=lambda v: v == 1)
        yield Requirement("FENCE_TYPE", "the polygon bit (4) set",
                          "polygon fences (the uploaded geofence) are not checked otherwise",
                          fix=lambda v: float(int(v) | FENCE_POLYGON_BIT),
                          ok=lambda v: bool(int(v) & FENCE_POLYGON_BIT))
    else:
        yield Requirement("GF_ACTION", "not 0 (2: hold, the default)", why,
                          fix=lambda _v: 2.0, ok=lambda v: v != 0)


def _distance_fences(needs: SortieNeeds, get: Callable[[str], float]) -> Iterable[Requirement]:
    if needs.firmware == "ardupilot":
        fences = int(get("FENCE_TYPE")) if get("FENCE_ENABLE") == 1 else 0
        margin = get("FENCE_MARGIN")
        if fences & FENCE_CIRCLE_BIT:
            reach = needs.farthest_m + needs.tracking_allowance_m + margin
            yield _at_least("FENCE_RADIUS", reach, f"the sortie flies {needs.farthest_m:.0f} m "
                            "from home; the circle fence would abort it into RTL", "m", 1.0)
        if fences & FENCE_ALT_MAX_BIT:
            yield _at_least("FENCE_ALT_MAX", needs.altitude_m + margin,
                            "the altitude fence would abort the sortie", "m", 1.0)
        return
    yield _at_least("GF_MAX_HOR_DIST", needs.farthest_m + needs.tracking_allowance_m,
                    f"the sortie flies {needs.farthest_m:.0f} m from home; the distance "
                    "limit would stop it", "m", 1.0, zero_is_off=True)
    yield _at_least("GF_MAX_VER_DIST", needs.altitude_m,
                    "the altitude limit would stop the sortie", "m", 1.0, zero_is_off=True)


def _return_altitude(needs: SortieNeeds, get: Callable[[str], float]) -> Iterable[Requirement]:
    """The RTL altitude must fit under the altitude fence, if there is one: an RTL (the
    sortie's own end, or a failsafe's) climbs to it before flying home. The fix lowers it
    to the sortie's altitude rather than raising the operator's ceiling."""
    if needs.firmware == "ardupilot":
        if not (get("FENCE_ENABLE") == 1 and int(get("FENCE_TYPE")) & FENCE_ALT_MAX_BIT):
            return
        ceiling = get("FENCE_ALT_MAX") - get("FENCE_MARGIN")
        name, scale = "RTL_ALT", 100.0
    else:
        ceiling = get("GF_MAX_VER_DIST")
        if ceiling <= 0:
            return
        name, scale = "RTL_RETURN_ALT", 1.0
    limit = ceiling * scale
    yield Requirement(name, f"<= {limit:g} {'cm' if scale == 100 else 'm'}",
                      "an RTL climbs to it first and would breach the altitude fence",
                      fix=lambda _v: min(needs.altitude_m * scale, limit), ok=lambda v: v <= limit)


def _first_waypoint(needs: SortieNeeds, get: Callable[[str], float]) -> Iterable[Requirement]:
    if needs.firmware == "px4":
        yield _at_least("MIS_DIST_1WP", needs.first_waypoint_m,
                        f"the first waypoint is {needs.first_waypoint_m:.0f} m from home and "
                        "PX4 refuses a mission whose first waypoint is farther", "m", 1.0,
                        zero_is_off=True)


def _speed(needs: SortieNeeds, get: Callable[[str], float]) -> Iterable[Requirement]:
    if needs.firmware == "px4":
        yield _at_least("MPC_XY_VEL_MAX", needs.speed_m_s,
                        f"PX4 caps the planned {needs.speed_m_s:g} m/s at it, so the sortie "
                        "would take longer than planned", "m/s", 1.0)
    elif needs.speed_m_s < ARDUPILOT_MIN_CHANGE_SPEED_M_S:
        yield Requirement("WPNAV_SPEED", f"<= {needs.speed_m_s * 100:g} cm/s",
                          "ArduPilot ignores a DO_CHANGE_SPEED below 0.2 m/s and flies "
                          "WPNAV_SPEED", fix=lambda _v: needs.speed_m_s * 100.0,
                          ok=lambda v: v <= needs.speed_m_s * 100.0)


def _acceptance_radius(needs: SortieNeeds, get: Callable[[str], float]) -> Iterable[Requirement]:
    name = "NAV_ACC_RAD" if needs.firmware == "px4" else "WPNAV_RADIUS"
    scale = 1.0 if needs.firmware == "px4" else 100.0
    limit = needs.tracking_allowance_m * scale
    default = FIRMWARE_PARAMETERS[needs.firmware][name].default
    yield Requirement(
        name, f"<= {limit:g} {'m' if scale == 1 else 'cm'}",
        "the vehicle turns for the next waypoint this far before a corner, and the plan "
        f"keeps only {needs.tracking_allowance_m:g} m beyond its margins for that",
        fix=lambda _v: min(default, limit), ok=lambda v: v <= limit + 1e-9)


def _predictive_fence(needs: SortieNeeds, get: Callable[[str], float]) -> Iterable[Requirement]:
    if needs.firmware == "px4":
        yield Requirement("GF_PREDICT", "0", "the predictive geofence triggers on the braking "
                          "distance at the planned speed, which exceeds the margins the plan "
                          "keeps along the fence", fix=lambda _v: 0.0, ok=lambda v: v == 0)


RULES: tuple[Rule, ...] = (_fence_enforced, _distance_fences, _return_altitude,
                           _first_waypoint, _speed, _acceptance_radius, _predictive_fence)


def checked_parameters(firmware: str) -> tuple[str, ...]:
    """Every parameter the rules and the flight model read, to fetch from a vehicle."""
    return tuple(FIRMWARE_PARAMETERS[firmware])


def requirements(needs: SortieNeeds, values: Mapping[str, float] | None = None
                 ) -> list[Requirement]:
    """What the sortie needs of each parameter, given the vehicle's ``values`` (defaults
    where it has none, so that the list with no vehicle is the firmware's default case)."""
    table = FIRMWARE_PARAMETERS[needs.firmware]
    values = dict(values or {})

    def get(name: str) -> float:
        return float(values.get(name, table[name].default))

    return [req for rule in RULES for req in rule(needs, get)]


def parameters_report(needs: SortieNeeds) -> list[dict[str, str]]:
    """The vehicle parameters a plan relies on, as report.json and ``show`` list them
    (the firmware's defaults standing in for a vehicle)."""
    return [{"name": r.name, "needed": r.needed, "why": r.why} for r in requirements(needs)]


def check(needs: SortieNeeds, values: Mapping[str, float]) -> list[ParamProblem]:
    """The problems of a vehicle's parameter ``values`` for this sortie (empty: none)."""
    found = []
    for req in requirements(needs, values):
        if req.name in values:
            problem = req.problem(float(values[req.name]))
            if problem is not None:
                found.append(problem)
    return found


def sortie_needs(firmware: str, speed_m_s: float, altitude_m: float,
                 home_xy: tuple[float, float], points_xy: np.ndarray,
                 tracking_allowance_m: float) -> SortieNeeds:
    """The needs of a sortie flying ``points_xy`` (local metres, home first)."""
    points = np.asarray(points_xy, float).reshape(-1, 2)
    offsets = np.hypot(points[:, 0] - home_xy[0], points[:, 1] - home_xy[1])
    first = float(offsets[1]) if len(offsets) > 1 else 0.0
    return SortieNeeds(firmware, speed_m_s, altitude_m, float(offsets.max(initial=0.0)),
                       first, tracking_allowance_m)


@dataclass(frozen=True)
class MissionFacts:
    """What a mission's own items say about how it is flown: its cruise altitude and speed,
    how it ends, and the places it flies through in a local frame centred on home."""

    firmware: str
    altitude_m: float
    speed_m_s: float
    end: str
    points_xy: np.ndarray


def mission_facts(bundle: MissionBundle) -> MissionFacts:
    """Read the facts off a bundle, also one from another tool: the altitude is the
    take-off's (else the first positional item's), the speed the first DO_CHANGE_SPEED's
    (else the default), the end the last item's command."""
    altitude = speed = None
    for item in bundle.mission:
        if item.command == MAV.MAV_CMD_NAV_TAKEOFF and altitude is None:
            altitude = item.z
        if item.command == MAV.MAV_CMD_DO_CHANGE_SPEED and speed is None and item.param2 > 0:
            speed = item.param2
    defaults = MissionSettings()
    if not (altitude and math.isfinite(altitude) and altitude > 0):
        altitude = defaults.altitude_m
    points = np.array(sortie_path(bundle), float).reshape(-1, 2)
    frame = LocalFrame(lon0=bundle.home[1], lat0=bundle.home[0])
    x, y = frame.to_local(points[:, 1], points[:, 0])
    return MissionFacts(bundle.firmware, float(altitude), float(speed or defaults.speed_m_s),
                        end_command(bundle), np.column_stack([x, y]))


def end_command(bundle: MissionBundle) -> str:
    """How the mission ends: land, rtl, loiter, none, or the last item's command number."""
    if not bundle.mission:
        return "none"
    names = {MAV.MAV_CMD_NAV_LAND: "land", MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH: "rtl",
             MAV.MAV_CMD_NAV_LOITER_UNLIM: "loiter"}
    return names.get(bundle.mission[-1].command, f"command {bundle.mission[-1].command}")


def bundle_time(facts: MissionFacts, values: Mapping[str, float] | None = None,
                wind: Wind | None = None) -> SortieTime:
    """The mission's flight time, with the vehicle's parameter ``values`` where given, in
    ``wind`` (None: calm air)."""
    known = FIRMWARE_PARAMETERS[facts.firmware]
    model = FlightModel(facts.firmware, facts.speed_m_s,
                        {k: float(v) for k, v in (values or {}).items() if k in known},
                        (0.0, 0.0) if wind is None else wind.velocity_at(facts.altitude_m))
    end = facts.end if facts.end in ("land", "rtl", "loiter") else "land"
    return model.sortie_time(facts.points_xy, facts.altitude_m, end)


def legs_clearance_m(bundle: MissionBundle) -> float:
    """How far the mission's legs keep from its own fence and no-fly zones (0 where they
    do not pass the safety gate): how far a vehicle flying a plan from another tool may
    stray from them."""
    try:
        gate = check_bundle(bundle)
    except SafetyViolation:
        return 0.0
    clearance = min(gate.min_fence_clearance_m, gate.min_nofly_clearance_m)
    return round(clearance, 2) if math.isfinite(clearance) else 0.0


def bundle_needs(facts: MissionFacts, tracking_allowance_m: float) -> SortieNeeds:
    """What the mission asks of the vehicle's parameters."""
    return sortie_needs(facts.firmware, facts.speed_m_s, facts.altitude_m, (0.0, 0.0),
                        facts.points_xy, tracking_allowance_m)
