"""Command line of the mock vehicle, shared by ``python -m sitl_mock`` and ``chaosmission sim``.

Both entry points add the same options with :func:`add_arguments`, turn them into a
:class:`VehicleConfig` with :func:`config_from_args` and run it with :func:`run_vehicle`,
so the two can never drift apart.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence

from chaosmission.core.errors import ChaosmissionError
from chaosmission.planning.flight_model import ARDUPILOT_AIRSPEED_MAX_M_S
from sitl_mock.config import (
    DEFAULT_CAPACITY,
    DEFAULT_URL,
    FaultConfig,
    FenceAction,
    Flavour,
    MissionEnd,
    SimulatorError,
    VehicleConfig,
)


def _home(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    try:
        lat, lon, alt = (float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"home {text!r} is not LAT,LON,ALT (degrees, degrees, metres AMSL)"
        ) from None
    return lat, lon, alt


def _wind(text: str) -> tuple[float, float]:
    try:
        speed, direction = (float(p) for p in text.split("@"))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"wind {text!r} is not SPEED@FROM_DEG (m/s, degrees it blows from)") from None
    return speed, direction


def _fraction(text: str) -> float:
    value = float(text)
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"{text} is not a fraction in [0, 1]")
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add every mock-vehicle option to ``parser``."""
    link = parser.add_argument_group("link")
    link.add_argument("--url", default=DEFAULT_URL,
                      help=f"MAVLink URL: udpout:HOST:PORT (default {DEFAULT_URL}, where ground "
                      "stations listen for PX4 SITL), udpin:HOST:PORT, tcpin:HOST:PORT "
                      "(TCP server, e.g. tcpin:127.0.0.1:5760) or tcp:HOST:PORT")
    link.add_argument("--allow-remote", action="store_true",
                      help="allow a non-loopback address (refused by default)")
    link.add_argument("--system-id", type=int, default=1, help="MAVLink system id (default 1)")
    vehicle = parser.add_argument_group("vehicle")
    vehicle.add_argument("--autopilot", choices=[f.value for f in Flavour], default="px4",
                         help="heartbeat, modes and mission storage of PX4 or ArduPilot")
    vehicle.add_argument("--home", type=_home, default=VehicleConfig().home,
                         metavar="LAT,LON,ALT",
                         help="home position, alt in m AMSL (write --home=-35.3,149.1,584 "
                         "when the latitude is negative)")
    vehicle.add_argument("--speed", type=float, default=10.0, help="cruise speed m/s")
    vehicle.add_argument("--capacity", type=int, default=None,
                         help="items storable per mission type (default "
                         + ", ".join(f"{f.value} {n}" for f, n in DEFAULT_CAPACITY.items()) + ")")
    vehicle.add_argument("--time-factor", type=float, default=1.0,
                         help="simulated seconds per wall-clock second")
    vehicle.add_argument("--item-timeout", type=float, default=0.25, metavar="S",
                         help="re-request a missing upload item after S s (default 0.25, "
                         "longer on a link measured to be slower)")
    vehicle.add_argument("--fence-action", choices=[a.value for a in FenceAction],
                         default="report", help="on a geofence breach: log it, or log and RTL")
    vehicle.add_argument("--mission-end", choices=[m.value for m in MissionEnd], default="hold",
                         help="after a mission without LAND/RTL: hold, land or RTL")
    world = parser.add_argument_group("world (apart from the firmware)")
    world.add_argument("--battery", type=float, default=100.0, metavar="PCT",
                       help="battery charge at start in percent (default 100; -1: none "
                       "reported), drained while armed")
    world.add_argument("--battery-endurance-min", type=float, default=20.0, metavar="MIN",
                       help="minutes of flight a full battery lasts (default 20)")
    world.add_argument("--no-fix", action="store_true", help="no GPS fix (and no position)")
    world.add_argument("--wind", type=_wind, default=None, metavar="SPEED@FROM_DEG",
                       help="wind: m/s and the direction it blows from (default calm)")
    world.add_argument("--max-airspeed", type=float, default=ARDUPILOT_AIRSPEED_MAX_M_S,
                       metavar="M_S", help="fastest airspeed, which limits ground speed into "
                       f"the wind (default {ARDUPILOT_AIRSPEED_MAX_M_S:g}, ArduCopter SITL's)")
    faults = parser.add_argument_group("fault injection")
    faults.add_argument("--drop-in", type=_fraction, default=0.0,
                        help="fraction of received messages to drop")
    faults.add_argument("--drop-out", type=_fraction, default=0.0,
                        help="fraction of sent messages to drop")
    faults.add_argument("--duplicate", type=_fraction, default=0.0,
                        help="fraction of messages (both ways) to deliver twice")
    faults.add_argument("--delay", type=float, default=0.0, help="delay of every message, s")
    faults.add_argument("--jitter", type=float, default=0.0, help="+/- random extra delay, s")
    faults.add_argument("--cut-after", type=int, default=None, metavar="N",
                        help="stop sending and receiving after N messages")
    faults.add_argument("--reject-item", type=int, default=None, metavar="K",
                        help="answer any upload's item K with MISSION_ACK MAV_MISSION_ERROR")
    faults.add_argument("--cut-at-item", type=int, default=None, metavar="K",
                        help="cut the link (silence both ways) when an upload's item K arrives")
    faults.add_argument("--fault-seed", type=int, default=0, help="seed of the fault RNG")
    output = parser.add_argument_group("output")
    output.add_argument("--log", default=None, metavar="FILE",
                        help="write a line per message, state change, mission event, breach")
    output.add_argument("--track", default=None, metavar="FILE",
                        help="write the flown track as GeoJSON (LineString with times) on exit")
    output.add_argument("--duration", type=float, default=None, metavar="S",
                        help="stop after S wall-clock seconds (default: run until Ctrl-C)")


def config_from_args(args: argparse.Namespace) -> VehicleConfig:
    """The :class:`VehicleConfig` the parsed options describe."""
    faults = FaultConfig(
        drop_in=args.drop_in,
        drop_out=args.drop_out,
        duplicate=args.duplicate,
        delay_s=args.delay,
        jitter_s=args.jitter,
        cut_after=args.cut_after,
        reject_item=args.reject_item,
        cut_at_item=args.cut_at_item,
        seed=args.fault_seed,
    )
    return VehicleConfig(
        url=args.url,
        system_id=args.system_id,
        flavour=Flavour(args.autopilot),
        home=args.home,
        speed=args.speed,
        capacity=args.capacity,
        time_factor=args.time_factor,
        item_timeout_s=args.item_timeout,
        fence_action=FenceAction(args.fence_action),
        mission_end=MissionEnd(args.mission_end),
        allow_remote=args.allow_remote,
        log_path=args.log,
        track_path=args.track,
        faults=faults,
        battery_percent=None if args.battery < 0 else args.battery,
        battery_endurance_min=args.battery_endurance_min,
        gps_fix=not args.no_fix,
        wind=args.wind,
        max_airspeed=args.max_airspeed,
    )


def run_vehicle(config: VehicleConfig, duration_s: float | None) -> int:
    """Run a vehicle until Ctrl-C or ``duration_s``; the track file is written on exit."""
    from sitl_mock.vehicle import MockVehicle  # the vehicle only when one is run

    vehicle = MockVehicle(config)
    print(
        f"sitl_mock: {config.flavour.value} vehicle {config.system_id} on {config.url} "
        f"(time x{config.time_factor:g}); Ctrl-C to stop",
        file=sys.stderr,
    )
    deadline = None if duration_s is None else time.monotonic() + duration_s
    with vehicle:
        try:
            while vehicle.running and (deadline is None or time.monotonic() < deadline):
                time.sleep(0.1)
        except KeyboardInterrupt:
            print("sitl_mock: stopped", file=sys.stderr)
    return 0


def run_from_args(args: argparse.Namespace) -> int:
    """Entry point for a parsed command line (``chaosmission sim`` uses this)."""
    if args.duration is not None and args.duration < 0:
        raise SimulatorError(f"--duration {args.duration} must not be negative")
    return run_vehicle(config_from_args(args), args.duration)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m sitl_mock``: same options and messages as ``chaosmission sim``."""
    parser = argparse.ArgumentParser(
        prog="python -m sitl_mock",
        description="A mock PX4/ArduPilot copter speaking MAVLink 2 on a loopback link.",
    )
    add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return run_from_args(args)
    except ChaosmissionError as exc:
        print(f"sitl_mock: {exc}", file=sys.stderr)
        return exc.exit_code
