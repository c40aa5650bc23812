"""The plan folder: path.geojson, report.json and the exports, written all or nothing.

Everything is first written into a hidden temporary folder beside the target and only
then moved into place, so that a failure at any point leaves no half-written folder.
An existing folder is replaced only when it holds nothing but a plan folder's own files
(path.geojson, report.json, preview.png, sortie-NN.*), never a folder of someone else's.
The folder is its owner's only (mode 700, files 600): it holds the whole patrol, and its
report.json the seed that regenerates it.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import mapping

from chaosmission.core.atomic import atomic_write_text, current_umask
from chaosmission.core.errors import ChaosmissionError
from chaosmission.planning.coverage import ENTRY
from chaosmission.planning.decomposition import Rect
from chaosmission.planning.pipeline import Plan
from chaosmission.planning.transitions import SafetyZone

# The plan folder holds the whole patrol and its seed: its owner's only (the umask may
# take more away, never add).
FOLDER_MODE = 0o700
FILE_MODE = 0o600


class OutputError(ChaosmissionError):
    """The output folder cannot be written."""

    exit_code = 2


def rects_lonlat(plan: Plan, rects: list[Rect]) -> np.ndarray:
    """Grid-frame rectangles as lon/lat polygons (an array of them), projected at once."""
    bounds = np.array([(r.u0, r.v0, r.u1, r.v1) for r in rects], float).reshape(-1, 4)
    u = bounds[:, [0, 2, 2, 0]].ravel()
    v = bounds[:, [1, 1, 3, 3]].ravel()
    x, y = plan.grid.to_local(u, v)
    lon, lat = plan.local.frame.to_geo(x, y)
    return shapely.polygons(np.column_stack([lon, lat]).reshape(-1, 4, 2))


def safety_zones(plan: Plan) -> list[SafetyZone]:
    """The distinct safety zones the path used, in order of first use."""
    zones: list[SafetyZone] = []
    for transition, _ in plan.path.transitions:
        if transition.zone not in zones:
            zones.append(transition.zone)
    return zones


def _rect_entry(plan: Plan, rect: Rect) -> dict:
    return {
        "corner_m": [rect.u0 - plan.grid.origin_u, rect.v0 - plan.grid.origin_v],
        "size_m": [rect.width, rect.height],
        "area_m2": rect.area,
    }


def report(plan: Plan) -> dict:
    """The report.json content: settings, seed, sub-regions, safety zones, metrics, timings.

    Corners are in metres in the grid frame, from the grid's origin (the lower-left corner
    of the free area's bounding box, rotated by ``grid_angle_deg``).
    """
    m, s = plan.metrics, plan.settings
    return {
        "seed": plan.seed,
        "k": s.k,
        "n1": s.n1,
        "loops": s.loops,
        "order": s.order,
        "resolution_m": s.resolution_m,
        "fence_margin_m": s.fence_margin_m,
        "nofly_margin_m": s.nofly_margin_m,
        "tracking_allowance_m": s.tracking_allowance_m,
        "firmware": s.firmware,
        "grid_angle_deg": plan.grid.angle_deg,
        "decomposition": plan.decomposition.method,
        "source": plan.field.source if plan.field else None,
        "frame": {"proj": "aeqd", "lon0": plan.local.frame.lon0, "lat0": plan.local.frame.lat0},
        "subregions": [{"id": r.id, **_rect_entry(plan, r.rect)}
                       for r in plan.decomposition.subregions],
        "small_subregions": list(plan.decomposition.small),
        "safety_zones": [{"pair": list(z.pair), "host": z.host, **_rect_entry(plan, z.rect)}
                         for z in safety_zones(plan)],
        "waypoints": m.waypoints,
        "nt": m.nt,
        "entries": int((plan.path.kind == ENTRY).sum()),
        "max_transition_steps": m.max_transition_steps,
        "transition_share": m.transition_share,
        "path_length_m": m.path_length_m,
        "free_area_m2": m.free_area_m2,
        "unreachable_m2": plan.unreachable_m2,
        "unreachable_pieces": plan.unreachable_pieces,
        "swath_m": m.swath_m,
        "coverage_fraction": m.coverage_fraction,
        "reach": None if plan.reach is None else {
            "field_area_m2": plan.reach.field_area_m2,
            "reach_area_m2": plan.reach.reach_area_m2,
            "inside_margins_area_m2": plan.reach.inside_area_m2,
            "reach_share_of_field": plan.reach.reach_share,
        },
        "lawnmower_ratio": m.lawnmower_ratio,
        "evenness_cv": m.evenness_cv,
        "method": s.method,
        "candidates": s.candidates if s.method == "guided" else None,
        "accept_share": s.accept_share if s.method == "guided" else None,
        "secret_bits": max(plan.seed.bit_length(), 128) if s.seed is None else
        plan.seed.bit_length(),
        "until_coverage": s.until_coverage,
        "completion_length_m": m.completion_length_m,
        "predictability": None if plan.predictability is None else
        plan.predictability.as_dict(),
        "surveillance": {
            "speed_m_s": s.speed_m_s,
            "firmware": s.firmware,
            "revisit_mean_min": m.surveillance.revisit_mean_min,
            "revisit_max_min": m.surveillance.revisit_max_min,
            "cells_revisited_share": m.surveillance.cells_revisited_share,
            "largest_gap_m2": m.surveillance.largest_gap_m2,
            "coverage_curve": list(m.surveillance.coverage_curve),
        },
        "violations": 0,
        "gate": {"legs": plan.gate.legs,
                 "min_fence_clearance_m": finite_or_none(plan.gate.min_fence_clearance_m),
                 "min_nofly_clearance_m": finite_or_none(plan.gate.min_nofly_clearance_m)},
        "timings_s": plan.timings_s,
    }


def finite_or_none(value: float) -> float | None:
    """A figure for JSON: None where it is not finite (JSON has no NaN or infinity)."""
    return value if math.isfinite(value) else None


def path_geojson(plan: Plan) -> dict:
    """The path (LineString, lon/lat), sub-regions and safety zones (Polygons) for any GIS."""
    features = [{
        "type": "Feature",
        "properties": {"kind": "path", "waypoints": plan.metrics.waypoints,
                       "length_m": plan.metrics.path_length_m, "seed": str(plan.seed)},
        "geometry": {"type": "LineString", "coordinates": np.round(plan.lonlat, 8).tolist()},
    }]
    zones = safety_zones(plan)
    regions = plan.decomposition.subregions
    polygons = _polygon_geometries(rects_lonlat(plan, [r.rect for r in regions]
                                                + [z.rect for z in zones]))
    properties = [{"kind": "subregion", "id": r.id} for r in regions] + [
        {"kind": "safety_zone", "id": k, "pair": list(z.pair), "host": z.host}
        for k, z in enumerate(zones)]
    features += [{"type": "Feature", "properties": props, "geometry": geometry}
                 for props, geometry in zip(properties, polygons, strict=True)]
    return {"type": "FeatureCollection", "features": features}


def _polygon_geometries(polygons: np.ndarray) -> list[dict]:
    """GeoJSON geometries of lon/lat polygons with their coordinates snapped to 1e-8
    degrees (about a millimetre): what shapely's mapping gives, taken from one vectorized
    set_precision and coordinate read instead of one per polygon."""
    snapped = shapely.set_precision(polygons, 1e-8)
    simple = ((shapely.get_type_id(snapped) == shapely.GeometryType.POLYGON)
              & (shapely.get_num_interior_rings(snapped) == 0) & ~shapely.is_empty(snapped))
    rings = shapely.get_exterior_ring(snapped[simple])
    coords, owner = shapely.get_coordinates(rings, return_index=True)
    cuts = np.flatnonzero(np.diff(owner)) + 1
    pieces = iter(np.split(coords, cuts) if len(coords) else [])
    return [{"type": "Polygon", "coordinates": (tuple(map(tuple, next(pieces).tolist())),)}
            if plain else mapping(polygon) for polygon, plain in zip(snapped, simple, strict=True)]


def write_json(path: Path, content: dict) -> None:
    """JSON with NaN refused (it is not JSON), UTF-8, trailing newline, written atomically."""
    atomic_write_text(path, json.dumps(content, indent=2, allow_nan=False) + "\n")


def write_path(plan: Plan, folder: Path) -> None:
    """path.geojson."""
    write_json(folder / "path.geojson", path_geojson(plan))


# What a plan folder holds; a folder holding anything else is never replaced.
OUTPUT_NAME = re.compile(r"(path\.geojson|report\.json|preview\.png|"
                         r"sortie-\d{2,}\.(plan|waypoints|geojson))")


def check_output_folder(out_dir: Path) -> None:
    """Refuse an --out that is a file, or a folder holding anything but a plan's files."""
    if out_dir.exists() and not out_dir.is_dir():
        raise OutputError(f"{out_dir}: exists and is not a folder; choose a new --out folder")
    if out_dir.is_dir():
        foreign = sorted(p.name for p in out_dir.iterdir() if not OUTPUT_NAME.fullmatch(p.name))
        if foreign:
            raise OutputError(f"{out_dir}: folder exists and is not a chaosmission output "
                              f"(it holds {foreign[0]}); choose an empty or new --out folder")


@contextmanager
def staged_folder(out_dir: Path) -> Iterator[Path]:
    """A temporary folder beside ``out_dir`` to write the plan folder into, moved to
    ``out_dir`` in one rename when the block ends, removed if it raises: the command writes
    the sorties while the plan's score is still being computed, and report.json after. Its
    name holds the command's process id (see :func:`remove_abandoned`)."""
    out_dir = Path(out_dir)
    check_output_folder(out_dir)
    try:
        out_dir.parent.mkdir(parents=True, exist_ok=True)
        remove_abandoned(out_dir)
        staging = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.{os.getpid()}.",
                                        dir=out_dir.parent))
    except OSError as exc:
        raise OutputError(f"{out_dir}: cannot create the folder ({exc.strerror})") from None
    try:
        staging.chmod(FOLDER_MODE & ~current_umask())
        yield staging
        for path in staging.iterdir():
            path.chmod(FILE_MODE & ~current_umask())
        _swap_in(staging, out_dir)
    except OSError as exc:
        shutil.rmtree(staging, ignore_errors=True)
        raise OutputError(f"{out_dir}: cannot write the plan folder ({exc.strerror})") from None
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise


def remove_abandoned(out_dir: Path) -> None:
    """Remove the staging folders of ``out_dir`` whose command is gone: one killed outright
    (SIGKILL, a power cut) could not remove its own, and it holds a patrol's files, which
    are as secret as the patrol. A folder of a process that still runs (or of another
    user's, which this one may not signal) is left alone."""
    abandoned = re.compile(rf"\.{re.escape(out_dir.name)}\.(\d+)\.[a-z0-9_]+")
    for path in out_dir.parent.iterdir():
        match = abandoned.fullmatch(path.name)
        if match and path.is_dir() and not _running(int(match.group(1))):
            shutil.rmtree(path, ignore_errors=True)


def _running(pid: int) -> bool:
    """Whether a process ``pid`` exists (this user's or another's)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):  # another user's, or no process id of ours
        return True
    return True


def _swap_in(staging: Path, out_dir: Path) -> None:
    if not out_dir.exists():
        staging.rename(out_dir)
        return
    old = out_dir.with_name(f".{out_dir.name}.old")
    shutil.rmtree(old, ignore_errors=True)
    out_dir.rename(old)
    try:
        staging.rename(out_dir)
    except OSError:
        old.rename(out_dir)  # put the previous plan back
        raise
    shutil.rmtree(old, ignore_errors=True)
