"""The command line's option groups, and the settings they stand for.

``plan``, ``upload`` and ``fly`` share the planning and mission options (``upload`` and ``fly``
plan a field first when given one) and ``upload`` and ``fly`` the link options; each option is
defined once, here, with the check that turns it into a setting or refuses it.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import TypeVar

from chaosmission.core.errors import ChaosmissionError
from chaosmission.mission.build import END_ACTIONS, FIRMWARES, MissionSettings
from chaosmission.mission.exports import DEFAULT_MAX_FENCE_ITEMS, FORMATS, Exporter, FieldFit
from chaosmission.mission.sorties import DEFAULT_ENDURANCE_MIN, DEFAULT_MAX_ITEMS, SortieLimits
from chaosmission.planning.coverage import ORDERS
from chaosmission.planning.flight_model import WIND_REFERENCE_M, FlightModel, Wind
from chaosmission.planning.guided import ACCEPT_SHARE, DEFAULT_CANDIDATES, LAP_MIN_SWATHS
from chaosmission.planning.metrics import DEFAULT_SWATH_M
from chaosmission.planning.pipeline import (
    DEFAULT_FENCE_MARGIN_M,
    DEFAULT_N1,
    DEFAULT_NOFLY_MARGIN_M,
    DEFAULT_RESOLUTION_M,
    PASS_COVERAGE,
    STEALTH,
    PlanSettings,
    tracking_allowance,
)
from chaosmission.vehicle.start import DEFAULT_MAX_START_OFFSET_M, StartOptions

DEFAULT_OUT_ROOT = Path("chaosmission-out")
FINITE_OPTIONS = ("k", "resolution_m", "fence_margin_m", "nofly_margin_m")


MAX_N1 = 10_000_000
# A seed is as secret as its bits: below 64, a computer can try every one.
GUESSABLE_SEED_BITS = 64
# The usual legal ceiling above the take-off point: 120 m in the EU's open category
# (Regulation 2019/947), 400 ft (121.9 m) under the US Part 107; 120 m keeps both.
DEFAULT_MAX_ALTITUDE_M = 120.0
CEILING_RULE = "120 m in the EU open category, 400 ft in the US under Part 107"
T = TypeVar("T")
_DEFAULTS = MissionSettings()


class UsageError(ChaosmissionError):
    """A command-line value that parses but makes no sense."""

    exit_code = 2


def _grid_angle(text: str) -> float | str:
    if text == "auto":
        return text
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected 'auto' or degrees, got {text!r}") from None


def add_plan_options(parser: argparse.ArgumentParser) -> None:
    """Every planning option, shared by ``plan``, ``upload`` and ``fly``."""
    g = parser.add_argument_group("planning")
    g.add_argument("--seed", type=int, default=None,
                   help="integer seed to replay a patrol; default: 128 secure random bits, "
                        "recorded in report.json (the seed regenerates the whole patrol: a "
                        "seed under 64 bits is guessable)")
    g.add_argument("--show-seed", action="store_true",
                   help="print the seed on the terminal (by default it is only in the plan "
                        "folder's report.json, which only its owner can read)")
    g.add_argument("--k", type=float, default=8.0,
                   help="Standard map parameter K (default 8: full mapping, largest Lyapunov "
                        "exponent in the paper)")
    g.add_argument("--n1", type=int, default=DEFAULT_N1,
                   help=f"chaotic iterations per loop, split by sub-region area "
                        f"(default {DEFAULT_N1})")
    g.add_argument("--loops", type=int, default=1,
                   help="loops of the coverage connected-path (default 1); guided: each "
                        "loop is a new pass over the whole field, lap included")
    g.add_argument("--order", choices=ORDERS, default="cw",
                   help="order of sub-regions: clockwise, counter-clockwise, or random per loop")
    g.add_argument("--resolution-m", type=float, default=DEFAULT_RESOLUTION_M,
                   help=f"grid cell size in metres (default {DEFAULT_RESOLUTION_M:g})")
    g.add_argument("--fence-margin-m", type=float, default=DEFAULT_FENCE_MARGIN_M,
                   help=f"keep this far inside the geofence (default {DEFAULT_FENCE_MARGIN_M:g})")
    g.add_argument("--nofly-margin-m", type=float, default=DEFAULT_NOFLY_MARGIN_M,
                   help=f"keep this far from no-fly zones (default {DEFAULT_NOFLY_MARGIN_M:g})")
    g.add_argument("--swath-m", type=float, default=None,
                   help=f"width of ground the sensor sees across the track, for the planner's "
                        f"choices and the coverage figures (default: what --camera-fov-deg "
                        f"sees at --altitude-m, else {DEFAULT_SWATH_M:g}); at most what the "
                        "camera sees")
    g.add_argument("--camera-fov-deg", type=float, default=None, metavar="H",
                   help="horizontal field of view of a camera pointing straight down, its "
                        "width across the track: the swath is derived from it and the "
                        "altitude (not with another --gimbal-pitch-deg or a fixed --heading)")
    g.add_argument("--grid-angle", type=_grid_angle, default="auto",
                   help="grid rotation in degrees, or 'auto' to align it with the field")
    g.add_argument("--decomposition", default="best",
                   choices=["best", "paper", "top_bottom", "bottom_top", "left_right",
                            "right_left", "greedy_rows", "greedy_columns", "largest_first"],
                   help="sub-region decomposition: fewest sub-regions over all methods (best), "
                        "over the paper's four merge directions (paper), or one by name")
    g.add_argument("--method", choices=["guided", "paper"], default="guided",
                   help="guided (default): secret-keyed Standard-map candidates chosen by "
                        "coverage; paper: the paper's covering procedure as written")
    g.add_argument("--candidates", type=int, default=DEFAULT_CANDIDATES,
                   help=f"guided: keyed orbits to choose each waypoint from (default "
                        f"{DEFAULT_CANDIDATES}); more cover faster but are easier to predict")
    g.add_argument("--accept-share", type=float, default=ACCEPT_SHARE, metavar="S",
                   help=f"guided: candidates within this share (0-1] of the best coverage per "
                        f"metre may be flown, the one farthest from an observer's likely guess "
                        f"is (default {ACCEPT_SHARE:g}); 1 is pure greed; lower gives up more "
                        f"coverage per metre for room to steer (bench/predictability.py "
                        f"prints the trade-off)")
    g.add_argument("--until-coverage", type=float, default=None, metavar="F",
                   help="guided: after the guided loops (--loops), a completion phase flies "
                        "to what is left until this share (0-1] of what the camera can reach "
                        f"is seen, then home (default with one loop: {PASS_COVERAGE:g}, one "
                        "complete pass)")
    g.add_argument("--complete", action="store_true",
                   help="guided: finish with a completion phase that sees every cell the "
                        "camera can reach (in the last pass, with --loops)")
    g.add_argument("--stealth", choices=list(STEALTH), default="default",
                   help="guided: low laps every sub-region with room for it and every long "
                        "corridor (least path for coverage, but the laps' corners can be "
                        "foreseen); default laps only "
                        f"sub-regions {LAP_MIN_SWATHS:g} swaths across; "
                        "high flies no laps "
                        "(about 10 %% more path to 90 %% coverage; docs/benchmarks.md, bench/"
                        "predictability.py)")
    g.add_argument("--no-predictability", action="store_true",
                   help="guided: skip the plan's own unpredictability score in report.json "
                        "(an observer who knows the method guesses a sample of the waypoints "
                        "while they are planned, which costs planning time)")
    g.add_argument("--no-perimeter", action="store_true",
                   help="guided: no lap of any sub-region's edges, edge candidates in every "
                        "sub-region instead (as --stealth high does)")


def _check_numbers(args: argparse.Namespace) -> None:
    """Refuse values that parse but cannot be planned with: not finite, negative, huge."""
    for name in (*FINITE_OPTIONS, "swath_m"):
        if getattr(args, name, None) is not None and not math.isfinite(getattr(args, name)):
            raise UsageError(f"--{name.replace('_', '-')} must be a finite number")
    if isinstance(args.grid_angle, float) and not math.isfinite(args.grid_angle):
        raise UsageError("--grid-angle must be 'auto' or a finite number of degrees")
    for name in ("fence_margin_m", "nofly_margin_m"):
        if getattr(args, name) < 0:
            raise UsageError(f"--{name.replace('_', '-')} must not be negative")
    if args.seed is not None and args.seed < 0:
        raise UsageError("--seed must be a non-negative integer")
    if args.n1 > MAX_N1:
        raise UsageError(f"--n1 must be at most {MAX_N1}")


def seed_warning(args: argparse.Namespace) -> str | None:
    """The warning for a ``--seed`` of fewer than :data:`GUESSABLE_SEED_BITS` bits."""
    seed = getattr(args, "seed", None)
    if seed is None or seed.bit_length() >= GUESSABLE_SEED_BITS:
        return None
    return (f"warning: the --seed given has {seed.bit_length()} bits, fewer than "
            f"{GUESSABLE_SEED_BITS}: it is guessable, and whoever guesses it can compute the "
            "whole patrol; leave --seed out for 128 secure random bits")


def settings_from(args: argparse.Namespace) -> PlanSettings:
    """The PlanSettings the parsed options ask for."""
    _check_numbers(args)
    for name in ("n1", "loops"):
        if getattr(args, name) < 1:
            raise UsageError(f"--{name} must be at least 1, got {getattr(args, name)}")
    for name in ("resolution_m", "swath_m"):
        if getattr(args, name) is not None and not getattr(args, name) > 0:
            raise UsageError(f"--{name.replace('_', '-')} must be positive")
    until = getattr(args, "until_coverage", None)
    if until is not None and not 0 < until <= 1:
        raise UsageError(f"--until-coverage must be in (0, 1], got {until}")
    if (until is None and not getattr(args, "complete", False) and args.loops == 1
            and getattr(args, "method", "guided") == "guided"):
        until = PASS_COVERAGE
    if getattr(args, "candidates", DEFAULT_CANDIDATES) < 1:
        raise UsageError("--candidates must be at least 1")
    share = getattr(args, "accept_share", ACCEPT_SHARE)
    if not 0 < share <= 1:  # also refuses nan
        raise UsageError(f"--accept-share must be in (0, 1], got {share}")
    firmware = getattr(args, "firmware", None) or PlanSettings.firmware
    allowance = getattr(args, "tracking_allowance_m", None)
    if allowance is None:
        wind = wind_from(args)
        allowance = tracking_allowance(firmware, 0.0 if wind is None else wind.speed_at(
            _option(args, "altitude_m", _DEFAULTS.altitude_m)))
    elif not (math.isfinite(allowance) and allowance >= 0):
        raise UsageError("--tracking-allowance-m must be a finite distance >= 0")
    speed = getattr(args, "speed_m_s", None) or PlanSettings.speed_m_s
    if not (math.isfinite(speed) and speed > 0):
        raise UsageError("--speed-m-s must be a positive number")
    return PlanSettings(
        method=getattr(args, "method", "guided"),
        candidates=getattr(args, "candidates", DEFAULT_CANDIDATES),
        accept_share=share,
        **_stealth(args),
        score_predictability=not getattr(args, "no_predictability", False),
        until_coverage=until,
        complete=True if getattr(args, "complete", False) else None,
        k=args.k, n1=args.n1, loops=args.loops, order=args.order,
        resolution_m=args.resolution_m, fence_margin_m=args.fence_margin_m,
        nofly_margin_m=args.nofly_margin_m, swath_m=swath(args)[0], grid_angle=args.grid_angle,
        decomposition=args.decomposition, seed=args.seed,
        speed_m_s=speed, firmware=firmware, tracking_allowance_m=allowance,
    )


def swath(args: argparse.Namespace) -> tuple[float, str | None]:
    """The swath in metres, and what the output should say about where it comes from.

    With ``--camera-fov-deg`` and a camera pointing straight down (no gimbal pitch, or -90)
    whose width lies across the track (no fixed heading), the camera sees
    2 h tan(H / 2) across the track from altitude h: that is the swath, and a wider
    ``--swath-m`` is refused (a narrower one is kept, for overlap). Otherwise the camera's
    footprint across the track is not known and ``--swath-m`` (or its default) is used.
    """
    given = getattr(args, "swath_m", None)
    fov = getattr(args, "camera_fov_deg", None)
    if fov is None:
        return (DEFAULT_SWATH_M if given is None else given), None
    if not (math.isfinite(fov) and 0 < fov < 180):
        raise UsageError(f"--camera-fov-deg must be between 0 and 180 degrees, got {fov:g}")
    pitch = getattr(args, "gimbal_pitch_deg", None)
    heading = getattr(args, "heading", None)
    kept = DEFAULT_SWATH_M if given is None else given
    if pitch is not None and pitch != -90:
        return kept, (f"the camera points at {pitch:g} degrees, not straight down (-90): the "
                      f"swath is not derived from --camera-fov-deg; the coverage figures use "
                      f"a {kept:g} m swath (--swath-m)")
    if heading is not None and heading != "track":
        return kept, ("with a fixed --heading the camera's width lies across the track only "
                      "where the track runs across that heading: the swath is not derived "
                      f"from --camera-fov-deg; the coverage figures use a {kept:g} m swath "
                      "(--swath-m)")
    altitude = _option(args, "altitude_m", _DEFAULTS.altitude_m)
    # To the centimetre below: the swath never exceeds what the camera sees.
    seen = math.floor(200.0 * altitude * math.tan(math.radians(fov) / 2.0)) / 100.0
    if given is not None and given > seen:
        raise UsageError(f"--swath-m {given:g} is wider than the {seen:.1f} m a camera of "
                         f"{fov:g} degrees (--camera-fov-deg) pointing straight down sees "
                         f"across the track from {altitude:g} m")
    if given is not None:
        return given, (f"swath {given:g} m (--swath-m), within the {seen:.1f} m the camera "
                       f"sees from {altitude:g} m")
    return seen, (f"swath {seen:g} m: what a camera of {fov:g} degrees pointing straight "
                  f"down sees across the track from {altitude:g} m above the take-off point")


def option_notes(args: argparse.Namespace) -> list[str]:
    """What the output says about how the options were taken: where the swath comes from,
    a gimbal pitch that ArduPilot rounds."""
    notes = [note for note in (swath(args)[1],) if note]
    pitch = getattr(args, "gimbal_pitch_deg", None)
    if (pitch is not None and _option(args, "firmware", _DEFAULTS.firmware) == "ardupilot"
            and pitch != round(pitch)):
        notes.append(f"ArduPilot stores the gimbal pitch in whole degrees: {pitch:g} is sent "
                     f"as {round(pitch)}")
    return notes


def _stealth(args: argparse.Namespace) -> dict:
    """The lap and edge-candidate settings of ``--stealth``, ``--no-perimeter`` on top."""
    preset = {"perimeter": True, **STEALTH[getattr(args, "stealth", "default")]}
    if getattr(args, "no_perimeter", False):
        preset["perimeter"] = False
    return preset


def add_mission_options(parser: argparse.ArgumentParser) -> None:
    """The options that turn a plan into sorties and files."""
    g = parser.add_argument_group("mission and vehicle")
    g.add_argument("--altitude-m", type=float, default=_DEFAULTS.altitude_m,
                   help=f"flight altitude above the take-off point (home), not above the "
                        f"ground under the path (default {_DEFAULTS.altitude_m:g})")
    g.add_argument("--max-altitude-m", type=float, default=DEFAULT_MAX_ALTITUDE_M, metavar="M",
                   help=f"ceiling above the take-off point for the flight and for an RTL's "
                        f"return altitude (default {DEFAULT_MAX_ALTITUDE_M:g}: {CEILING_RULE}); "
                        "raise it only where you are allowed to fly higher")
    g.add_argument("--speed-m-s", type=float, default=_DEFAULTS.speed_m_s,
                   help=f"cruise ground speed (default {_DEFAULTS.speed_m_s:g})")
    g.add_argument("--wind", type=wind_value, default=None, metavar="SPEED@FROM_DEG[@M]",
                   help=f"forecast wind: m/s, the direction it blows from (270: from the "
                        f"west) and the height it is for (default {WIND_REFERENCE_M:g} m); "
                        "ardupilot sorties are timed and sized in it (PX4's times stay "
                        "calm-air) and the tracking allowance grows with it; default: calm air")
    g.add_argument("--end", choices=END_ACTIONS, default=_DEFAULTS.end,
                   help="how each sortie ends: land at home (default), rtl (only where the "
                        "straight line home is safe; else the safe leg and land), or loiter "
                        "above home")
    g.add_argument("--firmware", choices=FIRMWARES, default=_DEFAULTS.firmware,
                   help="autopilot the files are for, and whose flight model times and "
                        "shapes the patrol (default px4)")
    g.add_argument("--tracking-allowance-m", type=float, default=None, metavar="M",
                   help="added to both margins while planning, for the vehicle's own "
                        "excursion from the planned line at corners (default: the "
                        "firmware's measured one, 3 for px4, 2 for ardupilot, plus 0.1 per m/s "
                        "of --wind at the flight altitude)")
    g.add_argument("--max-items", type=int, default=DEFAULT_MAX_ITEMS,
                   help=f"mission items the vehicle stores per sortie (default "
                        f"{DEFAULT_MAX_ITEMS}, PX4's default; ArduPilot on 16 KiB ~650)")
    g.add_argument("--endurance-min", type=float, default=DEFAULT_ENDURANCE_MIN,
                   help=f"flight time per battery, reserve already taken off (default "
                        f"{DEFAULT_ENDURANCE_MIN:g})")
    g.add_argument("--budget-km", type=float, default=None,
                   help="distance for the whole patrol; stop when it is reached "
                        "(default: fly the whole path)")
    g.add_argument("--max-fence-items", type=int, default=DEFAULT_MAX_FENCE_ITEMS,
                   help=f"fence vertices the vehicle stores; the fence is simplified "
                        f"(only ever made stricter) to fit (default {DEFAULT_MAX_FENCE_ITEMS})")
    g.add_argument("--video", action="store_true",
                   help="start video capture after take-off and stop it before the landing, "
                        "RTL or loiter (MAV_CMD_VIDEO_START_CAPTURE / STOP_CAPTURE)")
    g.add_argument("--gimbal-pitch-deg", type=float, default=None, metavar="P",
                   help="point the gimbal after take-off: -90 straight down, 0 ahead "
                        "(MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW; ArduPilot stores whole degrees)")
    g.add_argument("--heading", type=_heading, default=None, metavar="track|DEG",
                   help="heading on the legs: 'track' faces along each leg, a number of "
                        "degrees (0 north, 90 east) is fixed; PX4 takes it in each waypoint, "
                        "ArduPilot in a CONDITION_YAW item per waypoint, which counts against "
                        "--max-items (default: the firmware's own yaw mode)")
    g.add_argument("--format", type=_formats, default=FORMATS,
                   help=f"comma-separated files to write per sortie: {','.join(FORMATS)} "
                        "(default all)")


def _heading(text: str) -> str | float:
    if text.strip().lower() == "track":
        return "track"
    try:
        degrees = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected 'track' or degrees, got {text!r}") from None
    if not (math.isfinite(degrees) and 0 <= degrees < 360):
        raise argparse.ArgumentTypeError(f"expected degrees in [0, 360), got {text!r}")
    return degrees


def _formats(text: str) -> tuple[str, ...]:
    names = tuple(name.strip() for name in text.split(",") if name.strip())
    unknown = [name for name in names if name not in FORMATS]
    if unknown or not names:
        raise argparse.ArgumentTypeError(
            f"unknown format {', '.join(unknown) or repr(text)}; choose from {','.join(FORMATS)}")
    return names


def _option(args: argparse.Namespace, name: str, default: T) -> T:
    """An option's value, or its default when the command has no such option (or None).

    ``upload`` and ``fly`` plan through ``plan_into`` with parsers of their own, which may
    lack the mission options or give them other defaults.
    """
    value = getattr(args, name, None)
    return default if value is None else value


def mission_settings_from(args: argparse.Namespace) -> MissionSettings:
    """How sorties are flown, from the parsed options (within the altitude ceiling)."""
    settings = MissionSettings(
        altitude_m=_option(args, "altitude_m", _DEFAULTS.altitude_m),
        speed_m_s=_option(args, "speed_m_s", _DEFAULTS.speed_m_s),
        end=_option(args, "end", _DEFAULTS.end),
        firmware=_option(args, "firmware", _DEFAULTS.firmware),
        video=bool(getattr(args, "video", False)),
        gimbal_pitch_deg=_gimbal_pitch(args),
        heading=getattr(args, "heading", None),
        wind=wind_from(args),
    )
    check_ceiling(settings, _option(args, "max_altitude_m", DEFAULT_MAX_ALTITUDE_M))
    return settings


def _gimbal_pitch(args: argparse.Namespace) -> float | None:
    pitch = getattr(args, "gimbal_pitch_deg", None)
    if pitch is not None and not (math.isfinite(pitch) and -90 <= pitch <= 90):
        raise UsageError(f"--gimbal-pitch-deg must be between -90 (straight down) and 90, "
                         f"got {pitch:g}")
    return pitch


def check_ceiling(settings: MissionSettings, ceiling_m: float) -> None:
    """Refuse a flight altitude, or an RTL's return altitude (the firmware's default, which
    an RTL climbs to when it is higher), above ``ceiling_m`` over the take-off point."""
    if not (math.isfinite(ceiling_m) and ceiling_m > 0):
        raise UsageError("--max-altitude-m must be a positive number of metres")
    if ceiling_m == DEFAULT_MAX_ALTITUDE_M:
        ceiling = (f"the {ceiling_m:g} m ceiling over the take-off point ({CEILING_RULE}); "
                   "give --max-altitude-m only where you are allowed to fly higher")
    else:
        ceiling = f"the {ceiling_m:g} m ceiling (--max-altitude-m) over the take-off point"
    if settings.altitude_m > ceiling_m:
        raise UsageError(f"--altitude-m {settings.altitude_m:g} is above {ceiling}")
    if settings.end == "rtl":
        top = FlightModel(settings.firmware, settings.speed_m_s).return_altitude_m(
            settings.altitude_m)
        if top > ceiling_m:
            name = "RTL_RETURN_ALT" if settings.firmware == "px4" else "RTL_ALT"
            raise UsageError(f"--end rtl: an RTL climbs to {top:g} m ({settings.firmware}'s "
                             f"default {name}), above {ceiling}; or end with land or loiter")


def limits_from(args: argparse.Namespace) -> SortieLimits:
    """The sortie limits from the parsed options."""
    return SortieLimits(
        max_items=_option(args, "max_items", DEFAULT_MAX_ITEMS),
        endurance_min=_option(args, "endurance_min", DEFAULT_ENDURANCE_MIN),
        budget_km=getattr(args, "budget_km", None),
    )


def exporter_from(args: argparse.Namespace, fence_fit: FieldFit | None = None) -> Exporter:
    """The exporter for the options (bad mission options are refused here, before any
    planning work)."""
    return Exporter(mission_settings_from(args), limits_from(args), fence_fit,
                    tuple(_option(args, "format", FORMATS)))


def add_link_options(parser: argparse.ArgumentParser) -> None:
    """Add the options shared by ``upload`` and ``fly``: input, link, sortie, output."""
    parser.add_argument(
        "target",
        metavar="FIELD_OR_DIR_OR_PLAN",
        help="a field (.geojson/.json/.kml/.kmz, planned first), a `chaosmission plan` output "
        "folder, "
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
    add_start_options(parser)
    add_sim_options(parser)


def add_start_options(parser: argparse.ArgumentParser) -> None:
    """Where the vehicle must stand, its battery, and resuming a sortie cut short."""
    g = parser.add_argument_group("vehicle position, battery and resume")
    g.add_argument("--max-start-offset-m", type=float, default=DEFAULT_MAX_START_OFFSET_M,
                   metavar="M",
                   help="refuse a vehicle standing farther than this from the sortie's "
                        f"take-off point (default {DEFAULT_MAX_START_OFFSET_M:g}: GNSS error and "
                        "a hand-set home, never another field or launch point)")
    where = g.add_mutually_exclusive_group()
    where.add_argument("--no-position-check", action="store_true",
                       help="upload without reading where the vehicle stands")
    where.add_argument("--from-vehicle", action="store_true",
                       help="re-plan the first and last legs from where the vehicle stands "
                            "(take off and land there), through the safety gate")
    g.add_argument("--no-battery-check", action="store_true",
                   help="upload without comparing the vehicle's charge with what the "
                        "sortie needs")
    resume = g.add_mutually_exclusive_group()
    resume.add_argument("--resume-from", type=int, default=None, metavar="K",
                        help="upload the rest of the sortie from its item K, with a routed "
                             "leg from where the vehicle stands to it, and the same end")
    resume.add_argument("--resume", action="store_true",
                        help="as --resume-from, with K the item the vehicle kept as current "
                             "(PX4 keeps it after landing; ArduPilot does not)")


def add_sim_options(parser: argparse.ArgumentParser) -> None:
    """How the mock vehicle of --sim is set up: the world around it, not its firmware."""
    g = parser.add_argument_group("mock vehicle (--sim)")
    g.add_argument("--sim-at", type=_latlon, default=None, metavar="LAT,LON",
                   help="where the mock vehicle stands (default: the sortie's home)")
    g.add_argument("--sim-battery", type=float, default=100.0, metavar="PCT",
                   help="the mock's battery charge in percent (default 100); -1: none reported")
    g.add_argument("--sim-no-fix", action="store_true",
                   help="the mock vehicle has no GPS fix")
    g.add_argument("--sim-wind", type=_wind_at_vehicle, default=None, metavar="SPEED@FROM_DEG",
                   help="wind at the mock vehicle: m/s and the direction it blows from")


def _latlon(text: str) -> tuple[float, float]:
    try:
        lat, lon = (float(part) for part in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LAT,LON in degrees, got {text!r}") from None
    if not (-90 <= lat <= 90 and -180 <= lon <= 180):
        raise argparse.ArgumentTypeError(f"{text!r} is not a latitude,longitude")
    return lat, lon


def wind_value(text: str) -> tuple[float, ...]:
    """``SPEED@FROM_DEG[@HEIGHT_M]``: wind speed in m/s, the direction it blows from in
    degrees and, optionally, the height above ground it was measured or forecast at."""
    try:
        parts = tuple(float(part) for part in text.split("@"))
    except ValueError:
        parts = ()
    if len(parts) not in (2, 3):
        raise argparse.ArgumentTypeError(
            f"expected SPEED@FROM_DEG[@HEIGHT_M] (m/s @ degrees it blows from @ metres above "
            f"ground, default {WIND_REFERENCE_M:g}), got {text!r}")
    speed, direction, *height = parts
    if not (all(map(math.isfinite, parts)) and speed >= 0 and all(h > 0 for h in height)):
        raise argparse.ArgumentTypeError(f"{text!r}: the speed must be >= 0, the height above "
                                         "0, and all of them finite")
    return (speed, direction % 360.0, *height)


def _wind_at_vehicle(text: str) -> tuple[float, float]:
    """``SPEED@FROM_DEG``: the wind where the mock vehicle flies (no height: it is there)."""
    value = wind_value(text)
    if len(value) != 2:
        raise argparse.ArgumentTypeError(f"expected SPEED@FROM_DEG, got {text!r}")
    return value[0], value[1]


def wind_from(args: argparse.Namespace) -> Wind | None:
    """The --wind forecast, if one was given."""
    given = getattr(args, "wind", None)
    return None if given is None else Wind(*given)


def readiness_from(args: argparse.Namespace):
    """The vehicle checks before upload that the options ask for."""
    from chaosmission.vehicle.readiness import Readiness

    limit = args.max_start_offset_m
    if not (math.isfinite(limit) and limit >= 0):
        raise UsageError("--max-start-offset-m must be a finite distance >= 0")
    resuming = args.resume_from is not None or args.resume
    if resuming and args.no_position_check:
        raise UsageError("--resume and --resume-from need the vehicle's position (for the leg "
                         "to the item resumed from); leave out --no-position-check")
    start = StartOptions(max_offset_m=limit, check_position=not args.no_position_check,
                         from_vehicle=args.from_vehicle, resume_from=args.resume_from)
    return Readiness(start, check_battery=not args.no_battery_check,
                     endurance_min=getattr(args, "endurance_min", None),
                     resume_from_vehicle=args.resume)
