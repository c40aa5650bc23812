"""Before upload: the vehicle where the sortie starts, its legs from there, its battery.

End to end through ``cli.main`` and real mavsdk against the mock vehicle, which is started
where a test puts it (``--sim-at``), with the charge and fix a test gives it.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
import shapely

from chaosmission.cli.main import main
from chaosmission.core.items import MAV
from chaosmission.field.projection import LocalField, LocalFrame
from chaosmission.mission.qgc_plan import read_plan
from chaosmission.planning.safety import check_path
from chaosmission.vehicle.readiness import required_charge
from chaosmission.vehicle.start import Margins, compass, free_route, offset
from tests.conftest import MISSIONS

pytest.importorskip("sitl_mock")
HOME = (47.3924206, 8.5460132)  # missions/farm.geojson's take-off point
EAST_2KM = f"{HOME[0]},{HOME[1] + 0.0265}"
INSIDE = "47.3932,8.5500"  # 313 m east of home, in the field's free area
POND = "47.39393,8.54720"  # inside the farm's pond, a no-fly zone


@pytest.fixture(scope="module")
def farm20(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The farm in sorties of a 20-minute battery, three quarters of a pass: sortie 3 is the
    last, 15 minutes long, which leaves the battery room for routed legs."""
    out = tmp_path_factory.mktemp("start") / "farm20"
    assert main(["plan", str(MISSIONS / "farm.geojson"), "--seed", "5", "--until-coverage",
                 "0.75", "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def farm(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A third of a pass over the farm in short sorties (4 min each), for quick flights."""
    out = tmp_path_factory.mktemp("start") / "farm"
    argv = ["plan", str(MISSIONS / "farm.geojson"), "--seed", "5", "--endurance-min", "4",
            "--until-coverage", "0.3", "--out", str(out)]
    assert main(argv) == 0
    return out


def upload(farm: Path, *options: str) -> list[str]:
    return ["upload", "--sim", str(farm), "--sortie", "2", *options]


def one_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err, err
    return err


def test_offset_and_compass_name_distance_and_direction() -> None:
    distance, bearing = offset(HOME, (HOME[0], HOME[1] + 0.0265))
    assert distance == pytest.approx(2000.7, abs=0.1) and bearing == pytest.approx(90, abs=0.1)
    assert [compass(b) for b in (0, 44, 46, 180, 250, 315, 359)] == [
        "north", "north-east", "north-east", "south", "west", "north-west", "north"]


def test_a_vehicle_2_km_away_is_refused_with_distance_and_direction(
    farm: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(upload(farm, "--sim-at", EAST_2KM, "--quiet")) == 19
    assert one_line(capsys) == (
        f"chaosmission: {farm}/sortie-02.plan: the vehicle stands 2001 m east (bearing 90 deg) "
        "of the sortie's take-off point 47.3924206, 8.5460132, farther than "
        "--max-start-offset-m 30; not uploaded (wrong field or wrong vehicle? --from-vehicle "
        "re-plans the first and last legs from where it stands)")


def test_a_vehicle_within_the_offset_is_checked_and_uploaded(
    farm: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    at = f"{HOME[0] + 0.00018},{HOME[1]}"  # 20 m north
    assert main(upload(farm, "--sim-at", at)) == 0
    out = capsys.readouterr().out
    assert ("vehicle position checked: GPS FIX_3D with 14 satellites, 20.0 m north of the "
            "take-off point (at most 30 m)") in out
    assert "read back identical" in out
    assert main(upload(farm, "--sim-at", at, "--max-start-offset-m", "15", "--quiet")) == 19
    assert "the vehicle stands 20 m north (bearing 0 deg)" in one_line(capsys)


def test_no_fix_is_refused_and_the_check_can_be_skipped(
    farm: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(upload(farm, "--sim-no-fix", "--connect-timeout-s", "2", "--quiet")) == 19
    assert one_line(capsys).endswith(
        "sortie-02.plan: the vehicle reports no position (GPS fix NO_FIX, 0 satellites), so "
        "where the sortie starts cannot be checked; not uploaded (wait for a 3D fix, or "
        "--no-position-check)")
    assert main(upload(farm, "--sim-at", EAST_2KM, "--no-position-check")) == 0
    out = capsys.readouterr().out
    assert "position check skipped (--no-position-check)" in out
    assert "read back identical" in out


def test_a_start_whose_way_to_the_first_waypoint_breaks_a_margin_is_refused(
    farm: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # 27 m south of home lies about 5 m inside the geofence: the climb-out there keeps less
    # than the 5 m margin plus the 3 m tracking allowance.
    assert main(upload(farm, "--sim-at", f"{HOME[0] - 0.000243},{HOME[1]}", "--quiet")) == 3
    line = one_line(capsys)
    assert ("sortie-02.plan: the climb-out and the way to the first waypoint from where the "
            "vehicle stands does not keep the plan's margins plus the tracking allowance "
            "(8 m from the geofence, 13 m from no-fly zones): safety gate: leg 0") in line
    assert line.endswith("not uploaded")


def test_from_vehicle_re_plans_the_first_and_last_legs_and_flies_them_safely(
    farm20: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["fly", "--sim", str(farm20), "--sortie", "3", "--sim-at", INSIDE, "--from-vehicle",
            "--time-factor", "150"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    routed = re.search(r"re-planned the first and last legs from where the vehicle stands "
                       r"\(313.2 m east of the take-off point\): (\d+) m of routed legs", out)
    assert routed, out
    waypoints = [i for i in read_plan(farm20 / "sortie-03.plan").mission
                 if i.command == MAV.MAV_CMD_NAV_WAYPOINT]
    vehicle = tuple(float(v) for v in INSIDE.split(","))
    straight = (offset(vehicle, (waypoints[0].lat_deg, waypoints[0].lon_deg))[0]
                + offset((waypoints[-1].lat_deg, waypoints[-1].lon_deg), vehicle)[0])
    assert straight - 1 <= int(routed.group(1)) <= 1.5 * straight  # out and back
    flight = re.search(r"flown/estimate ([\d.]+)\); closest to the fence ([\d.]+) m "
                       r"\(margin 5 m\); to a no-fly zone ([\d.]+) m", out)
    assert flight, out
    assert 0.97 <= float(flight.group(1)) <= 1.03
    assert float(flight.group(2)) >= 5.0 and float(flight.group(3)) >= 10.0


def test_from_vehicle_refuses_when_no_safe_way_exists(
    farm: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for at in (POND, EAST_2KM):
        assert main(upload(farm, "--sim-at", at, "--from-vehicle", "--quiet")) == 3
        line = one_line(capsys)
        assert ("no safe way from where the vehicle stands to item 2 keeps the plan's margins "
                "plus the tracking allowance (8 m from the geofence, 13 m from no-fly zones); "
                "not uploaded") in line, line


def test_free_route_goes_round_a_zone_and_passes_the_gate() -> None:
    frame = LocalFrame(8.55, 47.4)
    local = LocalField(frame, shapely.box(0, 0, 200, 100), (shapely.box(80, 0, 120, 70),), None)
    margins = Margins(5.0, 10.0, "test")
    path = free_route(local, margins, np.array([20.0, 20.0]), np.array([180.0, 20.0]))
    assert path is not None
    polyline = np.array([[20.0, 20.0], *path])
    gate = check_path(polyline, local, 5.0, 10.0)
    assert gate.min_nofly_clearance_m >= 10.0 and gate.min_fence_clearance_m >= 5.0
    # Over the zone's top with its margin (y 80, x 70..130): 2 x hypot(50, 60) + 60.
    length = float(np.hypot(*np.diff(polyline, axis=0).T).sum())
    assert length == pytest.approx(2 * math.hypot(50, 60) + 60, abs=1.0)
    assert free_route(local, margins, np.array([100.0, 50.0]), np.array([180.0, 20.0])) is None
    closed = LocalField(frame, shapely.box(0, 0, 200, 100), (shapely.box(80, -10, 120, 110),),
                        None)
    assert free_route(closed, margins, np.array([20.0, 20.0]), np.array([180.0, 20.0])) is None


def test_required_charge_is_flight_time_over_endurance() -> None:
    assert required_charge(600.0, 20.0) == pytest.approx(50.0)
    assert required_charge(1200.0, 20.0) == pytest.approx(100.0)


def test_battery_below_what_the_sortie_needs_is_refused(
    farm: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(upload(farm, "--sim-battery", "80", "--quiet")) == 20
    line = one_line(capsys)
    match = re.fullmatch(
        rf"chaosmission: {re.escape(str(farm))}/sortie-02.plan: the vehicle's battery holds 80 "
        r"%, and the sortie needs at least (\d+) % \(([\d.]+) min of a full battery's 4 min, "
        r"--endurance-min\); not uploaded \(charge or change the battery, or "
        r"--no-battery-check\)", line)
    assert match, line
    shown_min = float(match.group(2))  # rounded to 0.1 min
    needed = int(match.group(1))
    lowest, highest = (math.ceil((shown_min + d) / 4 * 100) for d in (-0.05, 0.05))
    assert lowest <= needed <= highest
    assert needed > 80
    assert main(upload(farm, "--sim-battery", "80", "--no-battery-check")) == 0
    assert "battery check skipped (--no-battery-check)" in capsys.readouterr().out
    assert main(upload(farm, "--sim-battery", "100")) == 0
    assert re.search(r"battery checked: 100 % on board, the sortie needs \d+ %",
                     capsys.readouterr().out)


def test_a_vehicle_reporting_no_charge_is_refused(
    farm: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(upload(farm, "--sim-battery", "-1", "--quiet")) == 20
    assert "the vehicle reports no battery charge" in one_line(capsys)
