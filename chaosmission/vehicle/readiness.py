"""Is the vehicle ready for this sortie? Where it stands, the item to resume from, its charge.

Run on an open link before the parameter check and the upload, in this order: the item a
resumed sortie continues from (the operator's, or the one PX4 kept), the vehicle's position
and fix against the sortie's take-off point and the legs it will really fly from there
(:mod:`chaosmission.vehicle.start`, re-planned when asked), then the battery's charge
against what the sortie needs. Each refusal is one line with the vehicle range's exit code,
with nothing uploaded; each check skipped says so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from chaosmission.core.errors import BatteryTooLow, SafetyViolation, VehicleElsewhere
from chaosmission.planning.safety import check_bundle
from chaosmission.vehicle.session import VehicleSession
from chaosmission.vehicle.sortie import Say, Sortie, planned_endurance_min
from chaosmission.vehicle.start import (
    StartOptions,
    check_start_legs,
    compass,
    offset,
    refuse_position,
    replan,
    sortie_margins,
    start_legs,
    takeoff_point,
)
from chaosmission.vehicle.telemetry import read_charge, read_current_item, read_fix, request_streams


@dataclass(frozen=True)
class Readiness:
    """What is checked before upload: the start, the battery, the endurance, and whether
    the item to resume from is the vehicle's own."""

    start: StartOptions = StartOptions()
    check_battery: bool = True
    endurance_min: float | None = None
    resume_from_vehicle: bool = False


async def ready_sortie(vehicle: VehicleSession, sortie: Sortie, readiness: Readiness,
                       say: Say) -> Sortie:
    """Check the vehicle against the sortie; return the sortie to upload (re-planned from
    the vehicle's position when asked or when resuming)."""
    await request_streams(vehicle)
    start = readiness.start
    if readiness.resume_from_vehicle:
        start = replace(start, resume_from=await vehicle_resume_item(vehicle, sortie, say))
    if not start.check_position:
        say("position check skipped (--no-position-check): where the vehicle stands was not "
            "compared with the sortie's take-off point, and its way to the first waypoint "
            "was not checked")
    else:
        sortie = await _checked_start(vehicle, sortie, start, say)
    if readiness.check_battery:
        await _check_charge(vehicle, sortie, readiness.endurance_min, say)
    else:
        say("battery check skipped (--no-battery-check): the vehicle's charge was not "
            "compared with what the sortie needs")
    return sortie


async def _checked_start(vehicle: VehicleSession, sortie: Sortie, start: StartOptions,
                         say: Say) -> Sortie:
    fix = await read_fix(vehicle, vehicle.settings.connect_timeout_s)
    refuse_position(sortie, fix, start)
    margins = sortie_margins(sortie)
    distance, bearing = offset(takeoff_point(sortie.bundle), (fix.lat, fix.lon))
    where = ("at the take-off point" if distance < 0.5 else
             f"{distance:.1f} m {compass(bearing)} of the take-off point")
    if start.from_vehicle or start.resume_from is not None:
        new = replan(sortie, fix, margins, from_item=start.resume_from,
                     back_to_vehicle=start.from_vehicle)
        try:
            check_bundle(new.bundle)
        except SafetyViolation as exc:
            raise SafetyViolation(f"{sortie.path} re-planned: {exc}; not uploaded") from None
        check_start_legs(sortie, new.bundle, new.legs, margins, "a re-planned leg")
        what = (f"the rest of the sortie from item {start.resume_from}"
                if start.resume_from is not None else "the first and last legs")
        say(f"re-planned {what} from where the vehicle stands ({where}): "
            f"{new.routed_m:.0f} m of routed legs, checked with {margins.fence_m:g} m from "
            f"the geofence and {margins.nofly_m:g} m from no-fly zones")
        return replace(sortie, bundle=new.bundle)
    out, back = start_legs(sortie.bundle, (fix.lat, fix.lon))
    check_start_legs(sortie, sortie.bundle, [out], margins,
                     "the climb-out and the way to the first waypoint")
    check_start_legs(sortie, sortie.bundle, [back], margins, "the RTL's way home")
    say(f"vehicle position checked: GPS {fix.fix_type} with {fix.satellites} satellites, "
        f"{where} (at most {start.max_offset_m:g} m); its way to the first waypoint"
        f"{' and back' if back else ''} keeps {margins.fence_m:g} m from the geofence and "
        f"{margins.nofly_m:g} m from no-fly zones")
    return sortie


async def vehicle_resume_item(vehicle: VehicleSession, sortie: Sortie, say: Say) -> int:
    """The item the vehicle kept as current (PX4 keeps it after landing); ArduCopter
    resets its mission on disarm, so there the operator must name it."""
    name = str(sortie.path)
    if vehicle.firmware != "px4":
        raise VehicleElsewhere(
            f"{name}: ArduPilot resets its mission to the start when it disarms, so the "
            "vehicle does not know where the sortie stopped; give the item with "
            "--resume-from K (the last item reached, in the ground station's log); "
            "nothing uploaded")
    current = await read_current_item(vehicle)
    count = len(sortie.bundle.mission)
    if current is None or current[1] not in (0, count) or current[0] >= count:
        held = "no mission" if current is None else f"a mission of {current[1]} items"
        raise VehicleElsewhere(
            f"{name}: the vehicle holds {held}, not this sortie's {count} items, so it does "
            "not say where this sortie stopped; give the item with --resume-from K; "
            "nothing uploaded")
    say(f"resuming at item {current[0]}, the vehicle's current item of {count}")
    return current[0]


def required_charge(flight_s: float, endurance_min: float) -> float:
    """Percent of a full battery a sortie of ``flight_s`` needs, when a full one flies
    ``endurance_min`` with the reserve already taken off."""
    return 100.0 * flight_s / (endurance_min * 60.0)


async def _check_charge(vehicle: VehicleSession, sortie: Sortie, endurance_min: float | None,
                        say: Say) -> None:
    endurance = planned_endurance_min(sortie, endurance_min)
    flight_s = sortie.flight_time().total_s
    needed = required_charge(flight_s, endurance)
    charge = await read_charge(vehicle)
    name = str(sortie.path)
    if charge is None:
        raise BatteryTooLow(
            f"{name}: the vehicle reports no battery charge, so whether it lasts the "
            f"{flight_s / 60:.1f} min sortie cannot be checked; not uploaded (check the "
            "battery monitor, or --no-battery-check)")
    if charge < needed:
        raise BatteryTooLow(
            f"{name}: the vehicle's battery holds {math.floor(charge):.0f} %, and the sortie "
            f"needs at least {math.ceil(needed):.0f} % ({flight_s / 60:.1f} min of a full "
            f"battery's {endurance:g} min, --endurance-min); not uploaded (charge or change "
            "the battery, or --no-battery-check)")
    say(f"battery checked: {math.floor(charge):.0f} % on board, the sortie needs "
        f"{math.ceil(needed):.0f} %")
