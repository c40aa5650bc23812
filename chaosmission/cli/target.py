"""What a vehicle command's target names, and the link it goes over.

The target may be a field (planned here first, into a kept folder, so that the operator can
see, replay and audit exactly what was uploaded), the output folder of ``chaosmission plan``,
or a single .plan file. With ``--sim`` the link is to a mock vehicle started for the command.
"""

from __future__ import annotations

import argparse
import contextlib
from collections.abc import Iterator
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

from chaosmission.cli.options import DEFAULT_OUT_ROOT, wind_from
from chaosmission.cli.planning import plan_into
from chaosmission.core.errors import FieldError
from chaosmission.core.items import MAV, MissionBundle
from chaosmission.planning.pipeline import Plan
from chaosmission.vehicle.link import LinkSettings
from chaosmission.vehicle.sortie import Say, Sortie, load_sortie

FIELD_SUFFIXES = (".geojson", ".json", ".kml", ".kmz")


#: Most items per mission type the vehicle stores (see VehicleSession.upload_verified).
Capacity = dict[int, int]


def resolve_sortie(args: argparse.Namespace, say: Say) -> Sortie:
    """Find the sortie ``args.target`` names, planning a field first if it is one."""
    target = Path(args.target)
    if not target.exists():
        raise FieldError(f"{target}: no such file or folder")
    plan = None
    if target.is_file() and target.suffix.lower() in FIELD_SUFFIXES:
        plan, target = plan_here(args, target, say)
    return load_sortie(target, args.sortie, say, plan, wind_from(args))


def plan_here(args: argparse.Namespace, field: Path, say: Say) -> tuple[Plan, Path]:
    """Plan ``field`` into ``--out`` or a new timestamped folder, and say where it went."""
    out = args.out if args.out is not None else new_out_dir(DEFAULT_OUT_ROOT)
    args.field = str(field)
    plan, folder = plan_into(args, out)
    if getattr(args, "show_seed", False):
        say(f"planned {field} with seed {plan.seed} into {folder} (replay with --seed "
            f"{plan.seed})")
    else:
        say(f"planned {field} into {folder} (its report.json holds the seed that replays it)")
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
    world = SimWorld(getattr(args, "sim_at", None), getattr(args, "sim_battery", 100.0),
                     not getattr(args, "sim_no_fix", False), getattr(args, "sim_wind", None))
    with simulated_vehicle(bundle, time_factor=time_factor, world=world) as (url, storage):
        where = "" if world.at is None else f" at {world.at[0]:.7f}, {world.at[1]:.7f}"
        say(f"started a simulated {bundle.firmware} vehicle{where}; connecting on {url}")
        capacity = {mission_type: min(limit, storage) for mission_type, limit in capacity.items()}
        yield link_settings(args, url), capacity


def link_settings(args: argparse.Namespace, url: str) -> LinkSettings:
    """Build the link settings the options ask for, for ``url``."""
    return LinkSettings(url, args.timeout_s, args.connect_timeout_s, args.attempts)


@dataclass(frozen=True)
class SimWorld:
    """The mock vehicle's surroundings (--sim-*): where it stands (None: the sortie's home),
    its battery charge (negative: none reported), its GPS fix, the wind (m/s, from deg)."""

    at: tuple[float, float] | None = None
    battery_percent: float = 100.0
    gps_fix: bool = True
    wind: tuple[float, float] | None = None


@contextlib.contextmanager
def simulated_vehicle(
    bundle: MissionBundle, *, time_factor: float = 1.0, world: SimWorld | None = None
) -> Iterator[tuple[str, int]]:
    """Run a sitl_mock vehicle on a free loopback UDP port, at the bundle's home unless
    ``world`` puts it elsewhere (its own home is where it stands, as an autopilot's is).

    Yields the MAVSDK URL to reach it and its storage capacity per list.
    """
    from sitl_mock import MockVehicle, VehicleConfig, free_udp_port

    world = world or SimWorld()
    home = bundle.home if world.at is None else (*world.at, bundle.home[2])
    port = free_udp_port()
    config = VehicleConfig(
        url=f"udpout:127.0.0.1:{port}",
        flavour=bundle.firmware,
        home=home,
        time_factor=time_factor,
        battery_percent=None if world.battery_percent < 0 else world.battery_percent,
        gps_fix=world.gps_fix,
        wind=world.wind,
    )
    with MockVehicle(config):
        yield f"udpin://127.0.0.1:{port}", config.storage_capacity
