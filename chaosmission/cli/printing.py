"""What the vehicle commands print: step lines, the upload's progress bar, the summary."""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING

import numpy as np
from shapely.geometry import Polygon
from tqdm import tqdm

from chaosmission.cli.target import Capacity
from chaosmission.field.projection import LocalFrame, latitude_text, longitude_text
from chaosmission.vehicle.sortie import Say, Sortie

if TYPE_CHECKING:  # mavsdk is loaded only by the commands that talk to a vehicle
    from chaosmission.vehicle.session import VehicleSession
    from chaosmission.vehicle.transfer import UploadReport


def field_line(frame: LocalFrame, fence_local: Polygon) -> str:
    """Where the field lies on Earth and how large it is, so that a field in the wrong place
    (latitude and longitude swapped, a typo in a degree) shows at once."""
    minx, miny, maxx, maxy = fence_local.bounds
    lon, lat = frame.to_geo(np.array([(minx + maxx) / 2]), np.array([(miny + maxy) / 2]))
    return (f"field centre {latitude_text(float(lat[0]))}, {longitude_text(float(lon[0]))}; "
            f"geofence {maxx - minx:.0f} m east-west by {maxy - miny:.0f} m north-south")


def sayer(quiet: bool) -> Say:
    """Return ``say(text)``: a step line on stdout, silent with --quiet."""

    def say(text: str) -> None:
        if not quiet:
            print(text, flush=True)

    return say


async def upload_with_bar(
    vehicle: VehicleSession, sortie: Sortie, capacity: Capacity, quiet: bool
) -> UploadReport:
    """Upload and verify ``sortie`` on an open link, with a progress bar on stderr."""
    from chaosmission.vehicle.transfer import Hooks

    with ItemBar(enabled=not quiet and sys.stderr.isatty()) as bar:
        hooks = Hooks(on_progress=bar.update, on_retry=bar.note)
        return await vehicle.upload_verified(
            sortie.bundle, source=str(sortie.path), capacity=capacity, hooks=hooks
        )


def summary_line(sortie: Sortie, report: UploadReport) -> str:
    """Say in one line what is now verified on the vehicle."""
    counts = report.item_counts
    return (
        f"verified on {report.url} ({report.firmware}): {sortie.path} (sortie {sortie.number} "
        f"of {sortie.count}): {counts['mission']} mission, {counts['geofence']} geofence and "
        f"{counts['rally points']} rally items read back identical; mission "
        f"upload {report.mission_upload_s:.2f} s ({report.mission_items_per_s:.0f} items/s)"
    )


class ItemBar:
    """Show mission items sent as a tqdm bar on stderr, created on the first report."""

    def __init__(self, enabled: bool) -> None:
        self._enabled = enabled
        self._bar: tqdm | None = None

    def update(self, stage: str, done: int, total: int) -> None:
        """Move the bar to ``done`` of ``total`` items of ``stage``."""
        if not self._enabled:
            return
        if self._bar is None:
            self._bar = tqdm(total=total, desc=f"uploading {stage}", unit="item", file=sys.stderr)
        self._bar.n = done  # may go back to 0 when a lossy link makes the upload start over
        self._bar.refresh()

    def note(self, text: str) -> None:
        """Print a warning line on stderr without breaking the bar."""
        tqdm.write(f"chaosmission: {text}", file=sys.stderr)

    def __enter__(self) -> ItemBar:
        return self

    def __exit__(self, *_exc: object) -> None:
        if self._bar is not None:
            self._bar.close()


def duration_text(seconds: float) -> str:
    """Flight time as an operator reads it: ``48 min``, ``1 h 50 min``."""
    minutes = round(seconds / 60.0)
    return f"{minutes // 60} h {minutes % 60:02d} min" if minutes >= 60 else f"{minutes} min"
