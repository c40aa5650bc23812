"""``chaosmission upload``: send one sortie to a vehicle and verify it by read-back.

The input may be a field (planned here first, into a kept folder, so that the operator can
see, replay and audit exactly what was uploaded), the output folder of ``chaosmission
plan``, or a single .plan file. Whatever its origin, the sortie passes the independent
safety gate again before anything goes on the link: a .plan file may have been written by
another tool or edited by hand.

Before the upload the vehicle's parameters are read and checked against what the sortie
needs (:mod:`chaosmission.mission.preflight`), and the sortie is timed again with the vehicle's own
flight parameters against the endurance it was planned for: a problem is one line each and
exit code 2, with nothing uploaded. ``--set-params`` sets the needed values and reads them
back; ``--no-param-check`` skips the check and says so.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import math
import re
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import TYPE_CHECKING

from tqdm import tqdm

from chaosmission.cli.plan import add_plan_options, plan_into
from chaosmission.core.errors import FieldError, ParameterProblem, SafetyViolation
from chaosmission.core.items import MAV, MissionBundle
from chaosmission.mission.exports import add_mission_options
from chaosmission.mission.preflight import (
    MissionFacts,
    bundle_needs,
    bundle_time,
    check,
    checked_parameters,
    legs_clearance_m,
    mission_facts,
)
from chaosmission.mission.qgc_plan import read_plan
from chaosmission.mission.sorties import DEFAULT_ENDURANCE_MIN
from chaosmission.planning.pipeline import Plan
from chaosmission.planning.safety import check_bundle
from chaosmission.vehicle.link import DEFAULT_CONNECTION, LinkSettings

if TYPE_CHECKING:  # mavsdk is loaded only by the commands that talk to a vehicle
    from chaosmission.vehicle.session import UploadReport, VehicleSession

FIELD_SUFFIXES = (".geojson", ".json")
DEFAULT_OUT_ROOT = Path("chaosmission-out")
_SORTIE_NAME = re.compile(r"sortie-(\d+)\.plan")
#: Rounds of --set-params: enabling ArduPilot's fence brings its circle and altitude fences
#: into force, which may need setting in turn.
SET_PARAMS_ROUNDS = 3

Say = Callable[[str], None]
#: Most items per mission type the vehicle stores (see VehicleSession.upload_verified).
Capacity = dict[int, int]


@dataclass(frozen=True)
class Sortie:
    """The one sortie a run sends, where it came from, and its plan when planned here."""

    path: Path
    number: int
    count: int
    bundle: MissionBundle
    #: The plan, only when this run planned the field itself.
    plan: Plan | None = None


def add_link_options(parser: argparse.ArgumentParser) -> None:
    """Add the options shared by ``upload`` and ``fly``: input, link, sortie, output."""
    parser.add_argument(
        "target",
        metavar="FIELD_OR_DIR_OR_PLAN",
        help="a field (.geojson/.json, planned first), a `chaosmission plan` output folder, "
        "or a QGroundControl .plan file",
    )
    parser.add_argument(
        "--sortie", type=int, default=None, metavar="N",
        help="which sortie of a plan folder to send (default: the first)",
    )  # fmt: skip
    parser.add_argument(
        "--out", type=Path, default=None, metavar="DIR",
        help="when planning a field: the plan folder to keep (default: a new timestamped "
        f"folder under ./{DEFAULT_OUT_ROOT}/)",
    )  # fmt: skip
    parser.add_argument(
        "--timeout-s", type=float, default=None, metavar="S",
        help="MAVSDK's per-message link timeout (default 0.5); raise it for slow telemetry "
        "radios",
    )  # fmt: skip
    parser.add_argument(
        "--connect-timeout-s", type=float, default=10.0, metavar="S",
        help="how long to wait for the vehicle's first heartbeat (default 10)",
    )  # fmt: skip
    parser.add_argument(
        "--attempts", type=int, default=3, metavar="N",
        help="times a transfer is started over after MAVSDK gave up on a lossy link while "
        "the vehicle is still heard (default 3)",
    )  # fmt: skip
    parser.add_argument(
        "--quiet", action="store_true", help="no progress bar and no step-by-step lines"
    )
    params = parser.add_mutually_exclusive_group()
    params.add_argument(
        "--set-params", action="store_true",
        help="set the vehicle parameters the pre-flight check finds wrong to the values "
        "the sortie needs, and read them back, before uploading",
    )  # fmt: skip
    params.add_argument(
        "--no-param-check", action="store_true",
        help="upload without reading and checking the vehicle's parameters",
    )  # fmt: skip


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
    sortie = resolve_sortie(args, say)
    check_safe(sortie)
    with vehicle_link(args, sortie.bundle, say) as (settings, capacity):
        report = asyncio.run(_upload(sortie, settings, capacity, args))
    print(summary_line(sortie, report))
    return 0


async def _upload(
    sortie: Sortie, settings: LinkSettings, capacity: Capacity, args: argparse.Namespace
) -> UploadReport:
    from chaosmission.vehicle.session import open_vehicle

    async with open_vehicle(settings) as vehicle:
        await preflight(vehicle, sortie, args)
        return await upload_with_bar(vehicle, sortie, capacity, args.quiet)


async def preflight(vehicle: VehicleSession, sortie: Sortie, args: argparse.Namespace) -> None:
    """Check the vehicle's parameters against the sortie (or say that the check is
    skipped); with --set-params, set what is wrong, then check again. Raises
    :class:`ParameterProblem` with one line per problem left."""
    say = sayer(args.quiet)
    if args.no_param_check:
        say("parameter check skipped (--no-param-check): the vehicle's fences, speed limits "
            "and acceptance radius were not checked against this sortie")
        return
    facts = mission_facts(sortie.bundle)
    needs = bundle_needs(facts, tracking_allowance(sortie))
    names = checked_parameters(facts.firmware)
    values = await vehicle.read_parameters(names)
    problems = check(needs, values)
    for _ in range(SET_PARAMS_ROUNDS if args.set_params else 0):
        if not problems:
            break
        for problem in problems:  # a fix can bring a rule into force: check again after
            got = await vehicle.set_parameter(problem.name, problem.fix)
            say(f"set parameter {problem.name} from {problem.value:g} to {got:g}")
        values = await vehicle.read_parameters(names)
        problems = check(needs, values)
    lines = [problem.line() for problem in problems]
    if not problems:
        lines += endurance_problem(sortie, facts, values, args)
    if lines:
        hint = "" if args.set_params else "; --set-params sets the needed values"
        raise ParameterProblem("\n".join([*lines, f"{sortie.path}: not uploaded{hint}"]))
    say(f"vehicle parameters checked: {len(values)} read, none in the way of this sortie")


def tracking_allowance(sortie: Sortie) -> float:
    """How far the vehicle may stray from the sortie's legs: the allowance it was planned
    with (its folder's report.json), else how far its legs keep from its own fence."""
    allowance = (plan_report(sortie) or {}).get("tracking_allowance_m")
    if isinstance(allowance, int | float) and math.isfinite(allowance) and allowance >= 0:
        return float(allowance)
    return legs_clearance_m(sortie.bundle)


def endurance_problem(sortie: Sortie, facts: MissionFacts, values: dict[str, float],
                      args: argparse.Namespace) -> list[str]:
    """A line if the sortie, timed with the vehicle's own flight parameters, outlasts the
    endurance it was planned for (its report's, else --endurance-min)."""
    report = plan_report(sortie) or {}
    planned = (report.get("patrol") or {}).get("endurance_min")
    endurance = planned if isinstance(planned, int | float) else getattr(
        args, "endurance_min", None) or DEFAULT_ENDURANCE_MIN
    seconds = bundle_time(facts, values).total_s
    if seconds <= endurance * 60.0:
        return []
    return [f"flight time: {sortie.path.name} takes {seconds / 60:.1f} min with this vehicle's "
            f"parameters, over the {endurance:g} min endurance it was planned for; plan it "
            "again for this vehicle or with a shorter --endurance-min"]


def plan_report(sortie: Sortie) -> dict | None:
    """The report.json of the sortie's plan folder, when there is a readable one."""
    try:
        content = json.loads((sortie.path.parent / "report.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return content if isinstance(content, dict) else None


async def upload_with_bar(
    vehicle: VehicleSession, sortie: Sortie, capacity: Capacity, quiet: bool
) -> UploadReport:
    """Upload and verify ``sortie`` on an open link, with a progress bar on stderr."""
    from chaosmission.vehicle.session import Hooks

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


def sayer(quiet: bool) -> Say:
    """Return ``say(text)``: a step line on stdout, silent with --quiet."""

    def say(text: str) -> None:
        if not quiet:
            print(text, flush=True)

    return say


def resolve_sortie(args: argparse.Namespace, say: Say) -> Sortie:
    """Find the sortie ``args.target`` names, planning a field first if it is one."""
    target = Path(args.target)
    if not target.exists():
        raise FieldError(f"{target}: no such file or folder")
    if target.is_file() and target.suffix.lower() == ".plan":
        if args.sortie not in (None, 1):
            raise FieldError(f"{target} is a single sortie; --sortie {args.sortie} does not apply")
        return Sortie(target, 1, 1, read_plan(target))
    plan = None
    if target.is_file() and target.suffix.lower() in FIELD_SUFFIXES:
        plan, target = plan_here(args, target, say)
    if not target.is_dir():
        raise FieldError(
            f"{target}: expected a field (.geojson/.json), a plan folder or a .plan file"
        )
    sorties = sortie_files(target)
    number = 1 if args.sortie is None else args.sortie
    if number not in sorties:
        raise FieldError(
            f"{target} holds sorties {min(sorties)}..{max(sorties)}; there is no sortie {number}"
        )
    if len(sorties) > 1 and args.sortie is None:
        say(f"{target} holds {len(sorties)} sorties; sending sortie 1 (choose with --sortie N)")
    path = sorties[number]
    return Sortie(path, number, len(sorties), read_plan(path), plan)


def sortie_files(folder: Path) -> dict[int, Path]:
    """Map sortie numbers to the folder's ``sortie-NN.plan`` files; refuse a folder without."""
    found = {}
    for path in folder.iterdir():
        match = _SORTIE_NAME.fullmatch(path.name)
        if match and path.is_file():
            found[int(match.group(1))] = path
    if not found:
        raise FieldError(f"{folder}: no sortie-NN.plan files; is it a `chaosmission plan` folder?")
    return found


def plan_here(args: argparse.Namespace, field: Path, say: Say) -> tuple[Plan, Path]:
    """Plan ``field`` into ``--out`` or a new timestamped folder, and say where it went."""
    out = args.out if args.out is not None else new_out_dir(DEFAULT_OUT_ROOT)
    args.field = str(field)
    plan, folder = plan_into(args, out)
    say(f"planned {field} with seed {plan.seed} into {folder} (replay with --seed {plan.seed})")
    return plan, folder


def new_out_dir(root: Path) -> Path:
    """Return a not yet existing ``root/YYYYmmdd-HHMMSS[-n]`` folder name (UTC)."""
    stamp = datetime.now(timezone.utc).strftime("%Y%m%d-%H%M%S")
    candidate, n = root / stamp, 1
    while candidate.exists():
        n += 1
        candidate = root / f"{stamp}-{n}"
    root.mkdir(parents=True, exist_ok=True)
    return candidate


def check_safe(sortie: Sortie) -> None:
    """Re-run the independent safety gate on the sortie, naming its file on failure."""
    try:
        check_bundle(sortie.bundle)
    except SafetyViolation as exc:
        raise SafetyViolation(f"{sortie.path}: {exc}; not uploaded") from None


@contextlib.contextmanager
def vehicle_link(
    args: argparse.Namespace, bundle: MissionBundle, say: Say, *, time_factor: float = 1.0
) -> Iterator[tuple[LinkSettings, Capacity]]:
    """Yield the link settings and known capacity; with --sim, run a mock vehicle meanwhile.

    The capacity is what ``--max-items`` / ``--max-fence-items`` say the vehicle stores
    (the limits the sorties were planned for), and with --sim also the mock's own storage.
    """
    capacity = {
        MAV.MAV_MISSION_TYPE_MISSION: args.max_items,
        MAV.MAV_MISSION_TYPE_FENCE: args.max_fence_items,
    }
    if not args.sim:
        yield link_settings(args, args.connection), capacity
        return
    with simulated_vehicle(bundle, time_factor=time_factor) as (url, storage):
        say(f"started a simulated {bundle.firmware} vehicle; connecting on {url}")
        capacity = {mission_type: min(limit, storage) for mission_type, limit in capacity.items()}
        yield link_settings(args, url), capacity


def link_settings(args: argparse.Namespace, url: str) -> LinkSettings:
    """Build the link settings the options ask for, for ``url``."""
    return LinkSettings(url, args.timeout_s, args.connect_timeout_s, args.attempts)


@contextlib.contextmanager
def simulated_vehicle(
    bundle: MissionBundle, *, time_factor: float = 1.0
) -> Iterator[tuple[str, int]]:
    """Run a sitl_mock vehicle at the bundle's home on a free loopback UDP port.

    Yields the MAVSDK URL to reach it and its storage capacity per list.
    """
    from sitl_mock import MockVehicle, VehicleConfig, free_udp_port

    port = free_udp_port()
    config = VehicleConfig(
        url=f"udpout:127.0.0.1:{port}",
        flavour=bundle.firmware,
        home=bundle.home,
        time_factor=time_factor,
    )
    with MockVehicle(config):
        yield f"udpin://127.0.0.1:{port}", config.storage_capacity
