"""PX4 and ArduPilot in their own simulators take a sortie, check it and fly it as estimated.

Skipped, with the reason, where the SITL environment variables are unset (tests/sitl.py).
Each test plans missions/farm with a 4-minute endurance (a short sortie), uploads sortie 1
through the CLI and the real mavsdk client (parameter check and read-back included), then
flies it and compares what the vehicle reported with the plan: flown time against the
flight model's estimate, and the track's closest approach against the margins.
"""

from __future__ import annotations

import asyncio
import json
import re
from pathlib import Path

import numpy as np
import pytest

from chaosmission.cli.main import main
from chaosmission.core.items import MAV
from chaosmission.mission.preflight import bundle_time, mission_facts
from chaosmission.mission.qgc_plan import read_plan
from chaosmission.planning.flight_model import Wind
from chaosmission.vehicle.flight import FlightRecord, fly_sortie
from chaosmission.vehicle.link import LinkSettings
from chaosmission.vehicle.session import open_vehicle
from tests.conftest import MISSIONS
from tests.sitl import needs_ardupilot, needs_px4, simulator
from tests.test_resume import covered, share

#: The simulators run one at a time, on one worker when the suite runs in parallel: each needs
#: most of a core at its speed-up, and their instance numbers are chosen by free ports.
pytestmark = pytest.mark.xdist_group("simulators")
HOME = (47.3924206, 8.5460132, 488.0)  # missions/farm.geojson's home, 488 m AMSL
SPEEDUP = 10.0
FLIGHT_LIMIT_S = 120.0  # wall seconds for a 4-minute sortie at 10x


def _plan(tmp_path: Path, firmware: str, *options: str) -> Path:
    folder = tmp_path / f"farm-{firmware}{'-'.join(('', *options))}"
    argv = ["plan", str(MISSIONS / "farm.geojson"), "--seed", "5", "--firmware", firmware,
            "--endurance-min", "4", "--out", str(folder), *options]
    assert main(argv) == 0
    return folder


def _fly_rtl_ending(tmp_path: Path, firmware: str, url: str, number: int) -> str:
    """Upload and fly sortie ``number`` of the farm planned to end in RTL (the straight line
    home passes the gate there); check its time and clearances; return the flight line."""
    folder = _plan(tmp_path, firmware, "--end", "rtl")
    plan = folder / f"sortie-{number:02d}.plan"
    assert read_plan(plan).mission[-1].command == MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH
    argv = ["upload", str(folder), "--sortie", str(number), "--connection", url,
            "--connect-timeout-s", "60", "--set-params", "--no-battery-check", "--quiet"]
    assert main(argv) == 0
    record = asyncio.run(_fly(url, plan))
    _check_flight(folder, record, number)
    estimate = bundle_time(mission_facts(read_plan(plan))).total_s
    fence, nofly = record.clearances_m(read_plan(plan))
    return (f"{firmware} RTL ending: flown/estimate {record.flown_s / estimate:.3f} "
            f"({record.flown_s:.0f} s / {estimate:.0f} s), fence {fence:.1f} m, "
            f"no-fly {nofly:.1f} m")


async def _fly(url: str, plan: Path, rtl_after: int | None = None) -> FlightRecord:
    bundle = read_plan(plan)
    async with open_vehicle(LinkSettings(url, connect_timeout_s=60.0)) as vehicle:
        return await fly_sortie(vehicle, bundle.firmware, FLIGHT_LIMIT_S, rtl_after=rtl_after)


def _coverage(folder: Path, number: int, *records: FlightRecord) -> float:
    """The share of the plan's free cells the flights' tracks of sortie ``number`` cover
    together."""
    cells = [covered(folder, number, record.lat, record.lon) for record in records]
    return share(folder, number, np.logical_or.reduce(cells))


def _check_flight(folder: Path, record: FlightRecord, number: int = 1,
                  wind: Wind | None = None) -> None:
    plan = folder / f"sortie-{number:02d}.plan"
    bundle = read_plan(plan)
    estimate = bundle_time(mission_facts(bundle), wind=wind).total_s
    report = json.loads((folder / "report.json").read_text())
    assert estimate == pytest.approx(report["sorties"][number - 1]["flight_time_s"], abs=0.1)
    assert 0.90 <= record.flown_s / estimate <= 1.05, (record.flown_s, estimate)
    fence, nofly = record.clearances_m(bundle)
    assert fence >= 5.0 and nofly >= 10.0, (fence, nofly)  # the default margins, kept


@needs_px4
def test_px4_takes_checks_and_flies_an_rtl_sortie_as_estimated_and_resumes_one_cut_short(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Sortie 2 of the farm planned to end in RTL (sortie 1's straight line home is unsafe,
    # so it lands); ArduPilot's test flies a landing.
    folder = _plan(tmp_path, "px4", "--end", "rtl")
    plan = folder / "sortie-02.plan"
    assert read_plan(plan).mission[-1].command == MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH
    with simulator("px4", HOME, SPEEDUP) as sim:
        argv = ["upload", str(folder), "--sortie", "2", "--connection", sim.url,
                "--connect-timeout-s", "60"]
        assert main(argv) == 0
        out = capsys.readouterr().out
        assert "vehicle parameters checked" in out and "read back identical" in out
        assert "vehicle position checked: GPS" in out and "take-off point (at most 30 m)" in out
        assert "its way to the first waypoint and back keeps 8 m" in out
        record = asyncio.run(_fly(sim.url, plan))
        # The same sortie again, cut short by an RTL halfway (PX4 flies its own way home),
        # then resumed from the item PX4 kept as current; the simulated battery, drained by
        # the first flight, counts as changed.
        argv.append("--no-battery-check")
        assert main(argv) == 0
        waypoints = [i.seq for i in read_plan(plan).mission
                     if i.command == MAV.MAV_CMD_NAV_WAYPOINT]
        stop_after = waypoints[len(waypoints) // 2]
        cut = asyncio.run(_fly(sim.url, plan, rtl_after=stop_after))
        capsys.readouterr()
        assert main([*argv, "--resume"]) == 0
        out = capsys.readouterr().out
        assert f"resuming at item {stop_after + 1}, the vehicle's current item" in out
        rest = asyncio.run(_fly(sim.url, plan))
    _check_flight(folder, record, 2)
    estimate = bundle_time(mission_facts(read_plan(plan))).total_s
    whole, pair = _coverage(folder, 2, record), _coverage(folder, 2, cut, rest)
    print(f"PX4 SITL RTL ending: flown/estimate {record.flown_s / estimate:.3f} "
          f"({record.flown_s:.0f} s / {estimate:.0f} s), fence/no-fly "
          f"{record.clearances_m(read_plan(plan))}; whole sortie covered {whole:.2%}, cut at "
          f"item {stop_after} and resumed {pair:.2%}")
    assert pair >= whole - 0.005


@needs_ardupilot
def test_ardupilot_refuses_then_sets_its_parameters_and_flies_a_sortie_as_estimated(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = _plan(tmp_path, "ardupilot")
    with simulator("ardupilot", HOME, SPEEDUP) as sim:
        argv = ["upload", str(folder), "--connection", sim.url, "--connect-timeout-s", "60"]
        assert main(argv) == 2  # ArduCopter's default FENCE_ENABLE 0 ignores the geofence
        err = capsys.readouterr().err
        assert "parameter FENCE_ENABLE is 0; needs 1" in err and "not uploaded" in err
        assert main([*argv, "--set-params"]) == 0
        out = capsys.readouterr().out
        assert "set parameter FENCE_ENABLE from 0 to 1" in out
        assert "vehicle position checked: GPS" in out and "take-off point (at most 30 m)" in out
        assert "read back identical" in out
        record = asyncio.run(_fly(sim.url, folder / "sortie-01.plan"))
        print(_fly_rtl_ending(tmp_path, "ardupilot", sim.url, 1))
    _check_flight(folder, record)


#: ArduPilot SITL's wind for a forecast of 8 m/s from the west at 60 m, with turbulence; its
#: default square-root profile (SIM_WIND_T 0) blows about 6.5 m/s at the 40 m flight altitude.
SITL_WEST_WIND = {"SIM_WIND_SPD": 8.0, "SIM_WIND_DIR": 270.0, "SIM_WIND_TURB": 2.0}


@needs_ardupilot
def test_ardupilot_flies_a_sortie_planned_for_a_west_wind_in_that_wind_as_estimated(
    tmp_path: Path
) -> None:
    folder = _plan(tmp_path, "ardupilot", "--wind", "8@270")
    plan = folder / "sortie-01.plan"
    with simulator("ardupilot", HOME, SPEEDUP, SITL_WEST_WIND) as sim:
        argv = ["upload", str(folder), "--connection", sim.url, "--connect-timeout-s", "60",
                "--set-params", "--no-battery-check", "--quiet"]
        assert main(argv) == 0
        record = asyncio.run(_fly(sim.url, plan))
    calm = bundle_time(mission_facts(read_plan(plan))).total_s
    _check_flight(folder, record, wind=Wind(8.0, 270.0))
    estimate = bundle_time(mission_facts(read_plan(plan)), wind=Wind(8.0, 270.0)).total_s
    print(f"ArduCopter SITL in an 8 m/s west wind: flown/estimate "
          f"{record.flown_s / estimate:.3f} ({record.flown_s:.0f} s / {estimate:.0f} s; calm-air "
          f"estimate {calm:.0f} s), fence/no-fly {record.clearances_m(read_plan(plan))}")


PAYLOAD = ["--camera-fov-deg", "60", "--video", "--gimbal-pitch-deg", "-90", "--heading",
           "track"]


def _payload_plan(tmp_path: Path, firmware: str, *extra: str) -> Path:
    folder = tmp_path / f"farm-payload-{firmware}"
    argv = ["plan", str(MISSIONS / "farm.geojson"), "--seed", "5", "--firmware", firmware,
            "--endurance-min", "4", "--out", str(folder), "--quiet", *PAYLOAD, *extra]
    assert main(argv) == 0
    return folder


def _commands(folder: Path) -> list[int]:
    return [item.command for item in read_plan(folder / "sortie-01.plan").mission]


@needs_px4
def test_px4_takes_and_reads_back_the_camera_gimbal_video_and_heading_items(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = _payload_plan(tmp_path, "px4")
    commands = _commands(folder)
    assert commands.count(MAV.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW) == 1
    assert commands[:4] == [MAV.MAV_CMD_NAV_TAKEOFF, MAV.MAV_CMD_DO_CHANGE_SPEED,
                            MAV.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
                            MAV.MAV_CMD_VIDEO_START_CAPTURE]
    assert commands[-2:] == [MAV.MAV_CMD_VIDEO_STOP_CAPTURE, MAV.MAV_CMD_NAV_LAND]
    assert MAV.MAV_CMD_CONDITION_YAW not in commands  # PX4 keeps the waypoints' yaw
    with simulator("px4", HOME, SPEEDUP) as sim:
        argv = ["upload", str(folder), "--connection", sim.url, "--connect-timeout-s", "60"]
        assert main(argv) == 0
        assert "read back identical" in capsys.readouterr().out


@needs_ardupilot
def test_ardupilot_takes_and_reads_back_the_camera_gimbal_video_and_yaw_items(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = _payload_plan(tmp_path, "ardupilot", "--gimbal-pitch-deg", "-45.5")
    commands = _commands(folder)
    waypoints = commands.count(MAV.MAV_CMD_NAV_WAYPOINT) - 1  # item 0 is home
    assert commands.count(MAV.MAV_CMD_CONDITION_YAW) == waypoints
    assert commands[-2:] == [MAV.MAV_CMD_VIDEO_STOP_CAPTURE, MAV.MAV_CMD_NAV_LAND]
    gimbal = next(i for i in read_plan(folder / "sortie-01.plan").mission
                  if i.command == MAV.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW)
    assert gimbal.param1 == -46.0  # whole degrees, as AP_Mission stores them
    with simulator("ardupilot", HOME, SPEEDUP) as sim:
        argv = ["upload", str(folder), "--connection", sim.url, "--connect-timeout-s", "60",
                "--set-params"]
        assert main(argv) == 0
        assert "read back identical" in capsys.readouterr().out


async def _drain_battery(url: str, firmware: str) -> float | None:
    """Leave the battery at 30 % (ArduPilot: MAV_CMD_BATTERY_RESET) or switch it off (PX4's
    simulated battery reads 100 % while disarmed; its failure injection turns it off, read
    as 0 %); return the charge then read."""
    from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync
    from pymavlink.dialects.v20 import ardupilotmega as APM

    from chaosmission.vehicle.telemetry import read_charge, request_streams
    from chaosmission.vehicle.transfer import autopilot_message

    if firmware == "ardupilot":
        command = {"command": APM.MAV_CMD_BATTERY_RESET, "param1": 255.0, "param2": 30.0}
    else:
        command = {"command": APM.MAV_CMD_INJECT_FAILURE,
                   "param1": float(APM.FAILURE_UNIT_SYSTEM_BATTERY),
                   "param2": float(APM.FAILURE_TYPE_OFF)}
    async with open_vehicle(LinkSettings(url, connect_timeout_s=60.0)) as vehicle:
        direct = MavlinkDirectAsync(vehicle.system)
        try:
            fields = {"confirmation": 0, **{f"param{k}": 0.0 for k in range(1, 8)}, **command}
            await direct.send_command(autopilot_message(
                "COMMAND_LONG", await vehicle.system.get_system_id(), fields))
            await request_streams(vehicle)
            await asyncio.sleep(1.0)
            return await read_charge(vehicle)
        finally:
            direct.destroy()


async def _held_mission(url: str) -> list:
    """The mission items the vehicle holds (ArduPilot's home item 0 left out)."""
    from mavsdk.asyncio.plugins.mission_raw import MissionRawError

    async with open_vehicle(LinkSettings(url, connect_timeout_s=60.0)) as vehicle:
        try:
            items = await vehicle.mission_raw.download_mission()
        except MissionRawError:
            return []
    return [item for item in items if item.seq != 0 or vehicle.firmware != "ardupilot"]


@pytest.mark.parametrize("firmware", [
    pytest.param("px4", marks=needs_px4), pytest.param("ardupilot", marks=needs_ardupilot)])
def test_a_vehicle_2_km_away_or_with_a_low_battery_is_refused_and_holds_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], firmware: str
) -> None:
    folder = _plan(tmp_path, firmware)
    elsewhere = (HOME[0], HOME[1] + 0.0265, HOME[2])  # 2.0 km east
    with simulator(firmware, elsewhere, SPEEDUP) as sim:
        argv = ["upload", str(folder), "--connection", sim.url, "--connect-timeout-s", "60",
                "--set-params"]
        assert main(argv) == 19
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1, err
        refusal = re.search(r"the vehicle stands (\d+) m east \(bearing (\d+) deg\) of the "
                            r"sortie's take-off point 47.3924206, 8.5460132, farther than "
                            r"--max-start-offset-m 30; not uploaded", err[0])
        assert refusal, err[0]  # 2.0 km east, within the simulated GNSS noise
        assert 1995 <= int(refusal.group(1)) <= 2005 and 89 <= int(refusal.group(2)) <= 91
        charge = asyncio.run(_drain_battery(sim.url, firmware))
        assert charge == (30.0 if firmware == "ardupilot" else 0.0)
        assert main([*argv, "--no-position-check", "--quiet"]) == 20
        err = capsys.readouterr().err.strip()
        assert re.fullmatch(
            rf"chaosmission: {re.escape(str(folder))}/sortie-01.plan: the vehicle's battery "
            rf"holds {charge:.0f} %, and the sortie needs at least \d+ % \([\d.]+ min of a full "
            r"battery's 4 min, --endurance-min\); not uploaded \(charge or change the battery, "
            r"or --no-battery-check\)", err), err
        assert asyncio.run(_held_mission(sim.url)) == []
