"""``chaosmission upload``: send one sortie to a vehicle and verify it by read-back.

The target is resolved (:mod:`chaosmission.cli.target`), gated again, checked against the
vehicle's parameters (:mod:`chaosmission.vehicle.parameter_check`) and uploaded with read-back
(:mod:`chaosmission.vehicle.session`); this module only wires the options to those steps.
"""

from __future__ import annotations

import argparse
import asyncio
from typing import TYPE_CHECKING

from chaosmission.cli.options import (
    add_link_options,
    add_mission_options,
    add_plan_options,
    readiness_from,
)
from chaosmission.cli.printing import sayer, summary_line, upload_with_bar
from chaosmission.cli.target import Capacity, resolve_sortie, vehicle_link
from chaosmission.vehicle.link import DEFAULT_CONNECTION, LinkSettings
from chaosmission.vehicle.parameter_check import preflight
from chaosmission.vehicle.sortie import Sortie, check_safe

if TYPE_CHECKING:  # mavsdk is loaded only by the commands that talk to a vehicle
    from chaosmission.vehicle.transfer import UploadReport


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``upload`` sub-command."""
    parser = sub.add_parser(
        "upload",
        help="upload a sortie to a vehicle and verify it by read-back",
        description="Upload mission, geofence and rally points of one sortie with MAVSDK, "
        "download them again and compare item by item. Success is reported only after the "
        "read-back matches.",
    )
    add_link_options(parser)
    link = parser.add_mutually_exclusive_group()
    link.add_argument(
        "--connection", default=DEFAULT_CONNECTION, metavar="URL",
        help=f"MAVSDK connection URL: udpin://, tcpout://, serial:// "
        f"(default {DEFAULT_CONNECTION})",
    )  # fmt: skip
    link.add_argument(
        "--sim", action="store_true",
        help="start the built-in mock vehicle on a free loopback port and upload to it",
    )  # fmt: skip
    add_plan_options(parser)
    add_mission_options(parser)
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Resolve the sortie, gate it, upload it (to the mock with --sim) and verify it."""
    say = sayer(args.quiet)
    readiness_from(args)  # refuse contradictory vehicle options before any planning
    sortie = resolve_sortie(args, say)
    check_safe(sortie)
    with vehicle_link(args, sortie.bundle, say) as (settings, capacity):
        sortie, report = asyncio.run(_upload(sortie, settings, capacity, args))
    print(summary_line(sortie, report))
    return 0


async def _upload(
    sortie: Sortie, settings: LinkSettings, capacity: Capacity, args: argparse.Namespace
) -> tuple[Sortie, UploadReport]:
    from chaosmission.vehicle.readiness import ready_sortie
    from chaosmission.vehicle.session import open_vehicle

    say = sayer(args.quiet)
    async with open_vehicle(settings) as vehicle:
        sortie = await ready_sortie(vehicle, sortie, readiness_from(args), say)
        await preflight(vehicle, sortie, say, skip=args.no_param_check,
                        set_params=args.set_params, endurance_min=args.endurance_min)
        return sortie, await upload_with_bar(vehicle, sortie, capacity, args.quiet)
