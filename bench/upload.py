"""Upload speed over loopback against sitl_mock: mission items per second, with and without loss.

    python bench/upload.py [--runs 3] [--sizes 100 700] [--loss 0 0.2]
                                          [--timeout-s S]

For each size and loss fraction (each way), a fresh mock vehicle takes a full bundle (mission
of that many items, an 8-vertex fence, 2 rally points) through chaosmission.vehicle.session with
MAVSDK's default link timeout (or --timeout-s) and up to 5 attempts per transfer. The table
shows how many runs succeeded, the median mission upload time and its items per second, and
the median whole verified transfer (all three lists up and back), over the successful runs.
"""

from __future__ import annotations

import argparse
import asyncio
import statistics
import time

import shapely

from chaosmission.core.errors import VehicleLinkError
from chaosmission.core.items import MAV, MissionBundle, MissionItem
from chaosmission.field.fence import fence_items, rally_items
from chaosmission.vehicle.link import LinkSettings
from chaosmission.vehicle.session import upload_bundle_async
from chaosmission.vehicle.transfer import UploadReport
from sitl_mock import FaultConfig, MockVehicle, VehicleConfig, free_udp_port

HOME = (47.397742, 8.545594, 488.0)
RUN_LIMIT_S = 900.0


def bundle_of(n: int) -> MissionBundle:
    lat, lon, _ = HOME
    mission = tuple(
        MissionItem(i, MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV.MAV_CMD_NAV_WAYPOINT, int(i == 0),
                    1, 0.0, 0.5, 0.0, float("nan"), 473977420 + 11 * i, 85455940 - 7 * i, 40.0)
        for i in range(n)
    )
    fence = shapely.box(lon - 0.01, lat - 0.01, lon + 0.01, lat + 0.01)
    nofly = shapely.box(lon + 0.004, lat + 0.004, lon + 0.006, lat + 0.006)
    rally = rally_items([(lat + 0.001, lon + 0.001, 30.0), (lat - 0.002, lon, 25.0)])
    return MissionBundle(mission, fence_items(fence, [nofly]), rally, "px4", HOME)


def one_run(n: int, loss: float, seed: int, timeout_s: float | None) -> UploadReport | str:
    port = free_udp_port()
    config = VehicleConfig(
        url=f"udpout:127.0.0.1:{port}", home=HOME, capacity=max(n, 100),
        faults=FaultConfig(drop_in=loss, drop_out=loss, seed=seed),
    )
    settings = LinkSettings(
        f"udpin://127.0.0.1:{port}", timeout_s=timeout_s, connect_timeout_s=5.0, attempts=5
    )
    with MockVehicle(config):
        work = upload_bundle_async(bundle_of(n), settings, source=f"bench-{n}")
        try:
            return asyncio.run(asyncio.wait_for(work, RUN_LIMIT_S))
        except (VehicleLinkError, TimeoutError) as exc:
            return f"failed: {type(exc).__name__}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--sizes", type=int, nargs="+", default=[100, 700])
    parser.add_argument("--loss", type=float, nargs="+", default=[0.0, 0.2])
    parser.add_argument("--timeout-s", type=float, default=None,
                        help="MAVSDK per-message timeout (default: MAVSDK's 0.5 s)")
    args = parser.parse_args()
    print(f"{'items':>6} {'loss':>5} {'ok':>5} {'upload s':>9} {'items/s':>8} {'total s':>8}")
    for loss in args.loss:
        for n in args.sizes:
            started = time.monotonic()
            results = [one_run(n, loss, seed, args.timeout_s) for seed in range(args.runs)]
            reports = [r for r in results if isinstance(r, UploadReport)]
            row = f"{n:>6} {loss:>5.0%} {len(reports):>2}/{len(results):<2}"
            failures = sorted({r for r in results if isinstance(r, str)})
            if not reports:
                print(f"{row}   all {', '.join(failures)} ({time.monotonic() - started:.0f} s)")
                continue
            upload_s = statistics.median(r.mission_upload_s for r in reports)
            total_s = statistics.median(r.total_s for r in reports)
            figures = f"{upload_s:>9.2f} {n / upload_s:>8.0f} {total_s:>8.2f}"
            print(f"{row} {figures} {' '.join(failures)}")


if __name__ == "__main__":
    main()
