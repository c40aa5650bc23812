"""Checks that can refuse a field before any planning work: its grid's size and its reach.

A field too large for the planning grid, or reaching farther from home than one battery can
fly there and back, is refused by the stages that meet it (rasterizing, splitting into
sorties), but only after the expensive stages have run: a 30 km field at 4 m cells took
17 s and 1.5 GB to be told it is out of reach. The bounds here are cheap and never refuse
what the stages would accept: the grid holds at least the free area's cells, and a sortie
that covers the free area's farthest point flies at least the straight line there and
back, at no more than cruise speed, plus the take-off and the landing.
"""

from __future__ import annotations

import numpy as np
import shapely

from chaosmission.core.errors import PlanningError
from chaosmission.field.projection import frame_centred_on
from chaosmission.field.reader import Field
from chaosmission.mission.build import MissionSettings
from chaosmission.mission.sorties import SortieError, SortieLimits, flight_model
from chaosmission.planning.grid import MAX_CELLS
from chaosmission.planning.pipeline import PlanSettings


def check_field_fits(field: Field, plan: PlanSettings, mission: MissionSettings,
                     limits: SortieLimits) -> None:
    """Refuse ``field`` at once when its grid would be too large or part of its free area
    lies beyond one battery's round trip from home (see the module docstring)."""
    frame = frame_centred_on(field.geofence)
    fence = frame.geometry_to_local(field.geofence).buffer(-plan.fence_clearance_m)
    _check_cells(fence.area, plan.resolution_m)
    zones = [frame.geometry_to_local(z).buffer(plan.nofly_clearance_m) for z in field.nofly]
    free = fence.difference(shapely.union_all(zones)) if zones else fence
    if free.is_empty:
        return  # the grid refuses it by name
    points = shapely.get_coordinates(free)
    if field.home is not None:
        home = np.array(frame.to_local(*field.home), float)
        reach_m = float(np.hypot(*(points - home).T).max())
        where = "from home"
    else:  # home is the path start, somewhere free: the farthest point is half across
        reach_m = _diameter(shapely.get_coordinates(free.convex_hull)) / 2.0
        where = "from some point of it (the field has no home)"
    _check_reach(reach_m, where, plan, mission, limits)


def _check_cells(free_area_m2: float, resolution_m: float) -> None:
    """The grid has at least one cell per cell-sized piece of the fence inside its margin."""
    cells = free_area_m2 / resolution_m ** 2
    if cells > MAX_CELLS:
        raise PlanningError(f"a {resolution_m:g} m grid over this field has at least "
                            f"{cells:,.0f} cells (at most {MAX_CELLS:,}); use a coarser "
                            "--resolution-m")


def _check_reach(reach_m: float, where: str, plan: PlanSettings, mission: MissionSettings,
                 limits: SortieLimits) -> None:
    """The straight round trip to the farthest free point (less half a swath, which covers
    it from that far), with take-off and landing, within the endurance."""
    model = flight_model(mission)
    out_m = max(reach_m - plan.swath_m / 2.0, 0.0)
    seconds = (model.takeoff_s(mission.altitude_m) + model.landing_s(mission.altitude_m)
               + 2.0 * out_m / model.cruise_m_s)
    if seconds > limits.endurance_min * 60.0:
        raise SortieError(
            f"the free area reaches {reach_m / 1000:.2f} km {where}: covering its far end "
            f"takes at least {seconds / 60:.1f} min there and back with take-off and landing "
            f"at {mission.speed_m_s:g} m/s as {mission.firmware} flies it; --endurance-min is "
            f"{limits.endurance_min:g}")


def _diameter(points: np.ndarray) -> float:
    """Largest distance between two of a convex hull's vertices."""
    if len(points) < 2:
        return 0.0
    return float(np.hypot(points[:, None, 0] - points[None, :, 0],
                          points[:, None, 1] - points[None, :, 1]).max())

