"""Fly planned sorties on PX4 and ArduPilot SITL and compare them with what the plan promised.

For every sortie of each field and firmware: plan it (``chaosmission plan``, seed 5),
start a fresh simulator at the field's home, upload it through the CLI (parameter check
with --set-params, read-back), fly it (chaosmission.vehicle.flight) and measure from the vehicle's
own reports: flown time from arming to disarming against the flight model's estimate, the
track's closest approach to the fence and the no-fly zones against the margins, its
largest distance from the planned line (the excursion the tracking allowance covers), and the
share of what the camera can reach (R) seen from the reported positions of the sorties flown
so far, against the plan's coverage after that sortie.

    python bench/sitl_flights.py                       # farm and lshape, both firmwares
    python bench/sitl_flights.py --field farm --firmware px4 --sorties 1
    python bench/sitl_flights.py --fit                 # refit the flight model's constants
    python bench/sitl_flights.py --field farm --firmware ardupilot --wind 8@270 --sorties 1
    python bench/sitl_flights.py --fit-wind            # refit ArduPilot's wind constants

``--fit`` flies calibration missions instead (random legs of 5-180 m and turns of 0-180
degrees in a 680 m box, at 5 and 8 m/s) and fits the constants of
chaosmission/planning/flight_model.py by least squares on every leg's time, printing them
beside the module's. ``--wind SPEED@FROM_DEG`` plans with that forecast and flies in
ArduPilot SITL's own wind of the same speed and direction at 60 m (SIM_WIND_SPD, SIM_WIND_DIR,
SIM_WIND_TURB 2 by default, SIM_WIND_T at its default square-root profile: 6.5 m/s at 40 m
for 8 m/s); ``--fit-wind`` flies the 8 m/s calibration mission in that wind and fits
ARDUPILOT_AIRSPEED_MAX_M_S (by search, on every leg's time) and what a constant cost per
waypoint would add (least squares, at least 0), against the wind SITL really blows at the
flight altitude. The simulators come from the CHAOSMISSION_* variables (tests/sitl.py). At
the default 10x speed-up a 20-minute sortie takes about 2.5 minutes. Writes
bench/out/sitl_flights_FIELDS_FIRMWARES[_wind].csv, one per selection, so that a run of one
firmware keeps another's (or sitl_fit.csv, sitl_fit_wind.csv).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import io
import json
import math
import sys
from pathlib import Path

import numpy as np
import shapely

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from common import REPO, write_csv  # noqa: E402

import chaosmission.planning.flight_model as fm  # noqa: E402
from chaosmission.cli.fly import coverage_basis  # noqa: E402
from chaosmission.cli.main import main as cli  # noqa: E402
from chaosmission.cli.options import wind_value  # noqa: E402
from chaosmission.core.items import MAV, MissionBundle  # noqa: E402
from chaosmission.field.fence import fence_items, rally_items  # noqa: E402
from chaosmission.field.projection import LocalFrame  # noqa: E402
from chaosmission.mission.build import MissionSettings, build_mission  # noqa: E402
from chaosmission.mission.preflight import bundle_time, mission_facts  # noqa: E402
from chaosmission.mission.qgc_plan import read_plan, write_plan  # noqa: E402
from chaosmission.mission.sortie_geojson import sortie_path  # noqa: E402
from chaosmission.planning.metrics import flown_cells  # noqa: E402
from chaosmission.vehicle.flight import FlightRecord, fly_sortie  # noqa: E402
from chaosmission.vehicle.link import LinkSettings  # noqa: E402
from chaosmission.vehicle.session import open_vehicle  # noqa: E402
from chaosmission.vehicle.sortie import Sortie  # noqa: E402
from tests.sitl import HAVE_ARDUPILOT, HAVE_PX4, simulator  # noqa: E402

OUT = REPO / "bench" / "out"
HOME_ALT_M = 488.0
FIELDS = ("farm", "lshape")


def field_file(name: str) -> Path:
    """The field's file in missions/."""
    return REPO / "missions" / f"{name}.geojson"


def quietly(argv: list[str]) -> tuple[int, str]:
    """Run the CLI, keeping its output for the log."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
        code = cli(argv)
    return code, out.getvalue()


async def fly(url: str, bundle: MissionBundle, limit_s: float) -> FlightRecord:
    """Connect and fly the uploaded sortie."""
    async with open_vehicle(LinkSettings(url, connect_timeout_s=60.0)) as vehicle:
        return await fly_sortie(vehicle, bundle.firmware, limit_s)


def sim_wind(wind: fm.Wind | None, turbulence: float) -> dict[str, float]:
    """ArduPilot SITL's parameters for ``wind``: its speed at SIM_WIND_T_ALT (60 m, the
    default), below which SITL's default profile (SIM_WIND_T 0) is the flight model's own, so
    ``wind.velocity_at`` is what SITL blows at any altitude."""
    if wind is None:
        return {}
    return {"SIM_WIND_SPD": wind.speed_at(fm.WIND_REFERENCE_M), "SIM_WIND_DIR": wind.from_deg,
            "SIM_WIND_TURB": turbulence}


def upload_and_fly(plan: Path, speedup: float, params: dict[str, float] | None = None,
                   wind: fm.Wind | None = None) -> FlightRecord:
    """A fresh simulator at the sortie's home (with ``params``); upload through the CLI
    (in ``wind``), then fly."""
    bundle = read_plan(plan)
    home = (bundle.home[0], bundle.home[1], HOME_ALT_M)
    estimate = bundle_time(mission_facts(bundle), wind=wind).total_s
    with simulator(bundle.firmware, home, speedup, params) as sim:
        # The battery check is left out: a fresh simulator's charge says nothing of a flight
        # time, and a sortie sized to the whole endurance needs 100 % of it.
        code, log = quietly(["upload", str(plan), "--connection", sim.url, "--set-params",
                             "--no-battery-check", "--connect-timeout-s", "60", "--quiet"])
        if code != 0:
            raise RuntimeError(f"upload of {plan} failed ({code}): {log}")
        return asyncio.run(fly(sim.url, bundle, 120.0 + 3.0 * estimate / speedup))


def excursion_m(bundle: MissionBundle, record: FlightRecord) -> float:
    """The flown track's largest distance from the planned line, above 5 m."""
    frame = LocalFrame(lon0=bundle.home[1], lat0=bundle.home[0])
    lat, lon = np.array(sortie_path(bundle)).T
    line = shapely.LineString(np.column_stack(frame.to_local(lon, lat)))
    x, y = frame.to_local(record.lon, record.lat)
    airborne = record.alt_m > 5.0
    return float(shapely.distance(shapely.points(x[airborne], y[airborne]), line).max())


def measure(field: str, firmware: str, sorties: int | None, speedup: float,
            wind: fm.Wind | None = None, turbulence: float = 2.0) -> list[dict]:
    """Fly every sortie (or the first ``sorties``) of one field on one firmware, planned
    and flown in ``wind`` where given."""
    folder = OUT / "sitl" / f"{field}-{firmware}{'' if wind is None else '-wind'}"
    given = [] if wind is None else ["--wind", wind.text()]
    code, log = quietly(["plan", str(field_file(field)), "--seed", "5", "--firmware",
                         firmware, *given, "--out", str(folder)])
    if code != 0:
        raise RuntimeError(log)
    report = json.loads((folder / "report.json").read_text())
    rows: list[dict] = []
    seen = None
    for entry in report["sorties"][:sorties]:
        plan = folder / f"{entry['file']}.plan"
        bundle = read_plan(plan)
        record = upload_and_fly(plan, speedup, sim_wind(wind, turbulence), wind)
        fence, nofly = record.clearances_m(bundle)
        basis = coverage_basis(Sortie(plan, entry["sortie"], len(report["sorties"]), bundle))
        flown = flown_cells(basis.grid, basis.frame, basis.swath_m, record.lon, record.lat)
        seen = flown if seen is None else seen | flown
        row = {"field": field, "firmware": firmware, "sortie": entry["sortie"],
               "waypoints": entry["waypoints"], "length_km": entry["length_m"] / 1000,
               "estimate_min": entry["flight_time_s"] / 60, "flown_min": record.flown_s / 60,
               "flown_over_estimate": record.flown_s / entry["flight_time_s"],
               "fence_clearance_m": fence, "fence_margin_m": report["fence_margin_m"],
               "nofly_clearance_m": nofly, "nofly_margin_m": report["nofly_margin_m"],
               "max_excursion_m": excursion_m(bundle, record),
               "tracking_allowance_m": report["tracking_allowance_m"],
               "reach_seen_flown": float(seen.sum() / basis.grid.free.sum()),
               "reach_seen_planned": entry["coverage_after"]}
        print("  ".join(f"{k} {v:.3f}" if isinstance(v, float) else f"{k} {v}"
                        for k, v in row.items()), flush=True)
        rows.append(row)
    return rows


# -- the fit ---------------------------------------------------------------------------------

def calibration_plan(path: Path, firmware: str, seed: int, speed: float) -> Path:
    """Random legs (5-180 m, turns 0-180 degrees) in a 680 m box around the farm's home."""
    rng = np.random.default_rng(seed)
    home = (47.3924206, 8.5460132, HOME_ALT_M)
    frame = LocalFrame(lon0=home[1], lat0=home[0])
    lengths, turns = [5, 10, 20, 35, 60, 100, 180], [0, 20, 45, 70, 90, 110, 135, 160, 180]
    point, heading, points = np.zeros(2), rng.uniform(0, 2 * math.pi), []
    while len(points) < 120:
        length = rng.choice(lengths) * rng.uniform(0.9, 1.1)
        turn = math.radians(rng.choice(turns)) * rng.choice([-1, 1])
        new_heading = heading + (turn if points else 0.0)
        nxt = point + length * np.array([math.cos(new_heading), math.sin(new_heading)])
        if np.all(np.abs(nxt) < 300):
            points.append(nxt)
            point, heading = nxt, new_heading
    lon, lat = frame.to_geo(*np.array(points).T)
    mission = build_mission(list(zip(lat, lon, strict=True)), home,
                            MissionSettings(40.0, speed, "land", firmware))
    fence = fence_items(frame.geometry_to_geo(shapely.box(-340, -340, 340, 340)), ())
    bundle = MissionBundle(mission, fence, rally_items([(home[0], home[1], 40.0)]), firmware,
                           home)
    write_plan(bundle, path, cruise_speed=speed, hover_speed=speed)
    return path


def leg_data(bundle: MissionBundle, record: FlightRecord) -> tuple[np.ndarray, ...]:
    """Per waypoint-to-waypoint leg: measured seconds and the model's terms."""
    facts = mission_facts(bundle)
    waypoints = [i for i in bundle.mission if i.command == MAV.MAV_CMD_NAV_WAYPOINT
                 and i.frame != MAV.MAV_FRAME_GLOBAL]
    points = facts.points_xy  # home, the waypoints, home again (the landing)
    measured = np.diff([record.reached_s[i.seq] for i in waypoints])
    model = fm.FlightModel(bundle.firmware, facts.speed_m_s)
    lengths, start, end = fm.polyline_legs(points)
    legs = slice(1, len(measured) + 1)
    if bundle.firmware == "px4":
        base, *terms = model.px4_terms(lengths, start, end)
        return measured, base[legs], np.column_stack(terms)[legs]
    base = model.leg_times(points) - fm.ARDUPILOT_WAYPOINT_S * ~np.isnan(start)
    return measured, base[legs], np.ones((len(measured), 1))


def vertical_data(bundle: MissionBundle, record: FlightRecord) -> tuple[float, float]:
    """Measured take-off and landing minus the model's, without their fitted constants."""
    facts = mission_facts(bundle)
    model = fm.FlightModel(bundle.firmware, facts.speed_m_s)
    high = np.flatnonzero(record.alt_m >= facts.altitude_m - 0.5)
    takeoff = record.time_s[high[0]] - record.armed_s
    landing = record.disarmed_s - record.time_s[high[-1]]
    extra = fm.PX4_TAKEOFF_EXTRA_S if bundle.firmware == "px4" else fm.ARDUPILOT_TAKEOFF_EXTRA_S
    touch = fm.PX4_TOUCHDOWN_S if bundle.firmware == "px4" else fm.ARDUPILOT_TOUCHDOWN_S
    return (takeoff - (model.takeoff_s(facts.altitude_m) - extra),
            landing - (model.landing_s(facts.altitude_m) - touch))


def fit(firmware: str, speedup: float) -> list[dict]:
    """Fly the calibration missions and fit the firmware's constants."""
    folder = OUT / "sitl" / f"calibration-{firmware}"
    folder.mkdir(parents=True, exist_ok=True)
    measured, base, terms, vertical = [], [], [], []
    for seed, speed in ((0, 8.0), (2, 5.0)):
        plan = calibration_plan(folder / f"calibration-{seed}.plan", firmware, seed, speed)
        record = upload_and_fly(plan, speedup)
        got = leg_data(read_plan(plan), record)
        measured.append(got[0])
        base.append(got[1])
        terms.append(got[2])
        vertical.append(vertical_data(read_plan(plan), record))
    coef, *_ = np.linalg.lstsq(np.vstack(terms), np.concatenate(measured) - np.concatenate(
        base), rcond=None)
    names = (["PX4_CORNER_S", "PX4_CORNER_FAST_S", "PX4_TURN_S_PER_DEG", "PX4_LAG_S"]
             if firmware == "px4" else ["ARDUPILOT_WAYPOINT_S"])
    prefix = "PX4" if firmware == "px4" else "ARDUPILOT"
    takeoff, touchdown = np.mean(vertical, axis=0)
    rows = [{"firmware": firmware, "constant": n, "fitted": float(c), "module": getattr(fm, n)}
            for n, c in zip(names, coef, strict=True)]
    rows += [{"firmware": firmware, "constant": f"{prefix}_TAKEOFF_EXTRA_S",
              "fitted": float(takeoff), "module": getattr(fm, f"{prefix}_TAKEOFF_EXTRA_S")},
             {"firmware": firmware, "constant": f"{prefix}_TOUCHDOWN_S",
              "fitted": float(touchdown), "module": getattr(fm, f"{prefix}_TOUCHDOWN_S")}]
    for m, b, t in zip(measured, base, terms, strict=True):
        ratio = m.sum() / (b + t @ coef).sum()
        print(f"{firmware}: legs flown / fitted model {ratio:.3f}, rms "
              f"{np.sqrt(((m - b - t @ coef) ** 2).mean()):.2f} s over {len(m)} legs")
    for row in rows:
        print(f"  {row['constant']:24} fitted {row['fitted']:8.3f}   module {row['module']:8.3f}")
    return rows


def fit_wind(wind: fm.Wind, turbulence: float, speedup: float) -> list[dict]:
    """Fly the 8 m/s calibration mission in SITL's ``wind`` and fit the wind constants."""
    folder = OUT / "sitl" / "calibration-wind"
    folder.mkdir(parents=True, exist_ok=True)
    plan = calibration_plan(folder / "calibration-wind.plan", "ardupilot", 0, 8.0)
    record = upload_and_fly(plan, speedup, sim_wind(wind, turbulence))
    bundle = read_plan(plan)
    facts = mission_facts(bundle)
    blowing = wind.velocity_at(facts.altitude_m)
    measured = leg_data(bundle, record)[0]
    legs = slice(1, len(measured) + 1)
    waypoints = ~np.isnan(fm.polyline_legs(facts.points_xy)[1][legs])
    best = None
    for airspeed in np.arange(7.0, 16.01, 0.25):
        fm.ARDUPILOT_AIRSPEED_MAX_M_S = float(airspeed)
        model = fm.FlightModel("ardupilot", facts.speed_m_s, wind_m_s=blowing)
        base = model.leg_times(facts.points_xy)[legs]
        extra = max(float((measured - base).sum()) / max(int(waypoints.sum()), 1), 0.0)
        rms = float(np.sqrt(((measured - base - extra * waypoints) ** 2).mean()))
        whole = model.sortie_time(facts.points_xy, facts.altitude_m, facts.end).total_s
        if best is None or rms < best[2]:
            best = (float(airspeed), extra, rms, record.flown_s / whole)
    airspeed, extra, rms, ratio = best
    print(f"ardupilot in wind {wind.text()} (SITL {math.hypot(*blowing):.2f} m/s at "
          f"{facts.altitude_m:g} m, turbulence {turbulence:g}): rms {rms:.2f} s over "
          f"{len(measured)} legs; flown {record.flown_s:.0f} s, flown / fitted model {ratio:.3f}")
    print(f"  ARDUPILOT_AIRSPEED_MAX_M_S   fitted {airspeed:8.3f}")
    print(f"  a cost per waypoint would be {extra:8.3f} s")
    return [{"constant": "ARDUPILOT_AIRSPEED_MAX_M_S", "fitted": airspeed},
            {"constant": "cost_per_waypoint_s", "fitted": extra},
            {"constant": "rms_s", "fitted": rms}, {"constant": "flown_over_model",
                                                     "fitted": ratio}]


def flights_csv(fields: list[str], firmwares: list[str], wind: fm.Wind | None) -> Path:
    """Where a run of these fields and firmwares writes its sorties' rows."""
    name = "_".join(["sitl_flights", *fields, *firmwares, *(["wind"] if wind else [])])
    return OUT / f"{name}.csv"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--field", action="append", choices=FIELDS)
    parser.add_argument("--firmware", action="append", choices=("px4", "ardupilot"))
    parser.add_argument("--sorties", type=int, default=None, help="first N sorties only")
    parser.add_argument("--speedup", type=float, default=10.0)
    parser.add_argument("--fit", action="store_true", help="refit the model's constants")
    parser.add_argument("--wind", type=wind_value, default=None, metavar="SPEED@FROM_DEG",
                        help="plan with this forecast and fly in SITL's wind of it "
                             "(ArduPilot only)")
    parser.add_argument("--turbulence", type=float, default=2.0, help="SIM_WIND_TURB")
    parser.add_argument("--fit-wind", action="store_true",
                        help="refit ArduPilot's wind constants (default wind 8@270)")
    args = parser.parse_args()
    wind = None if args.wind is None else fm.Wind(*args.wind)
    available = {"px4": HAVE_PX4, "ardupilot": HAVE_ARDUPILOT}
    firmwares = [f for f in (args.firmware or available) if available[f]]
    if not firmwares:
        sys.exit("no SITL found: set CHAOSMISSION_PX4_SITL / CHAOSMISSION_ARDUPILOT_SITL "
                 "(docs/vehicles.md)")
    if args.fit:
        rows = [row for firmware in firmwares for row in fit(firmware, args.speedup)]
        write_csv(str(OUT / "sitl_fit.csv"), rows)
        return
    if args.fit_wind:
        write_csv(str(OUT / "sitl_fit_wind.csv"),
                  fit_wind(wind or fm.Wind(8.0, 270.0), args.turbulence, args.speedup))
        return
    if wind is not None:
        firmwares = [f for f in firmwares if f == "ardupilot"]
    rows: list[dict] = []
    out = flights_csv(args.field or FIELDS, firmwares, wind)
    for field in args.field or FIELDS:
        for firmware in firmwares:
            rows += measure(field, firmware, args.sorties, args.speedup, wind,
                            args.turbulence)
            write_csv(str(out), rows)  # kept as it grows
    for firmware in firmwares:
        ratios = [r["flown_over_estimate"] for r in rows if r["firmware"] == firmware]
        print(f"{firmware}: {len(ratios)} sorties, flown / estimate {min(ratios):.3f}-"
              f"{max(ratios):.3f}")
    for field in args.field or FIELDS:
        for firmware in firmwares:
            last = [r for r in rows if r["field"] == field and r["firmware"] == firmware][-1]
            flown, planned = last["reach_seen_flown"], last["reach_seen_planned"]
            print(f"{field} {firmware}: after sortie {last['sortie']} the reported positions "
                  f"saw {flown:.2%} of R, the plan {planned:.2%} "
                  f"({100 * (flown - planned):+.2f} points)")


if __name__ == "__main__":
    main()
