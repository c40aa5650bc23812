"""The mock vehicle's world, set apart from its firmware: where it stands, its GPS fix, its
battery, the wind, and what each flavour keeps as the current item after a flight."""

from __future__ import annotations

import math

import numpy as np
import pytest

from chaosmission.core.items import MissionItem
from chaosmission.planning.flight_model import FlightModel
from sitl_mock import MAV
from sitl_mock.flight import ground_speed_limit
from tests.test_sitl_mock import HOME, MISSION, fly, item, vehicle_and_gcs


@pytest.mark.parametrize(("from_deg", "ux", "uy", "expected"), [
    (0.0, 0.0, 1.0, 6.0),  # into a 6 m/s wind from the north: 12 - 6
    (0.0, 0.0, -1.0, 18.0),  # with it
    (90.0, 0.0, 1.0, math.sqrt(12**2 - 6**2)),  # across it: part of the airspeed holds track
])
def test_ground_speed_limit_is_the_airspeed_left_by_the_wind(
    from_deg: float, ux: float, uy: float, expected: float
) -> None:
    assert ground_speed_limit((6.0, from_deg), ux, uy, 12.0) == pytest.approx(expected)
    assert ground_speed_limit((0.0, from_deg), ux, uy, 12.0) == pytest.approx(12.0)
    assert ground_speed_limit((13.0, 90.0), 0.0, 1.0, 12.0) == 0.5  # cannot hold the track


def _out_and_back(metres: float) -> list[MissionItem]:
    north = HOME[0] + metres / 111_200.0
    return [item(0, 0, 0, MAV.MAV_CMD_NAV_TAKEOFF, z=20.0), item(1, north, HOME[1]),
            item(2, HOME[0], HOME[1]), item(3, HOME[0], HOME[1], MAV.MAV_CMD_NAV_LAND, z=0.0)]


def _flown_s(**options: object) -> float:
    with vehicle_and_gcs(time_factor=80.0, speed=10.0, **options) as (vehicle, gcs):
        assert gcs.upload(MISSION, _out_and_back(500.0)).result == MAV.MAV_MISSION_ACCEPTED
        fly(gcs, vehicle, timeout=10.0)
        times = {e.text: e.sim_time for e in vehicle.events if e.kind == "STATE"}
    return times["disarmed after landing"] - times["armed"]


def test_wind_slows_the_legs_into_it_only() -> None:
    calm = _flown_s()
    windy = _flown_s(wind=(6.0, 0.0), max_airspeed=12.0)
    # 500 m north into the wind at 6 m/s instead of 10, on the firmware's clock (its ramps
    # at 6 m/s too), and 500 m back with it at 10 (held).
    leg = np.array([(0.0, 0.0), (500.0, 0.0)])
    slowed = (FlightModel("px4", 6.0).leg_times(leg).sum()
              - FlightModel("px4", 10.0).leg_times(leg).sum())
    assert slowed > 500.0 / 6.0 - 500.0 / 10.0 - 5.0
    assert windy - calm == pytest.approx(slowed, abs=1.0)


def test_battery_drains_while_armed_and_is_reported() -> None:
    with vehicle_and_gcs(time_factor=80.0, battery_percent=50.0,
                         battery_endurance_min=10.0) as (vehicle, gcs):
        assert gcs.recv("BATTERY_STATUS", 2.0).battery_remaining == 50
        assert gcs.upload(MISSION, _out_and_back(300.0)).result == MAV.MAV_MISSION_ACCEPTED
        fly(gcs, vehicle, timeout=10.0)
        times = {e.text: e.sim_time for e in vehicle.events if e.kind == "STATE"}
        armed_s = times["disarmed after landing"] - times["armed"]
        expected = math.floor(50.0 - 100.0 * armed_s / 600.0)
        status = gcs.recv("SYS_STATUS", 3.0, lambda m: m.battery_remaining == expected)
        assert status is not None, expected
    with vehicle_and_gcs(battery_percent=None) as (_vehicle, gcs):
        assert gcs.recv("BATTERY_STATUS", 2.0).battery_remaining == -1


def test_no_fix_reports_no_position() -> None:
    with vehicle_and_gcs(gps_fix=False) as (_vehicle, gcs):
        gps = gcs.recv("GPS_RAW_INT", 2.0)
        assert gps.fix_type == MAV.GPS_FIX_TYPE_NO_FIX and gps.satellites_visible == 0
        position = gcs.recv("GLOBAL_POSITION_INT", 2.0)
        assert (position.lat, position.lon) == (0, 0)


@pytest.mark.parametrize(("flavour", "kept"), [("px4", 3), ("ardupilot", 0)])
def test_after_an_rtl_px4_keeps_the_item_it_flew_to_and_ardupilot_resets(
    flavour: str, kept: int
) -> None:
    first = 1 if flavour == "ardupilot" else 0
    mission = [item(k, HOME[0] + 0.0005 * k, HOME[1]) for k in range(first, 6)]
    if flavour == "ardupilot":
        mission = [item(0, *HOME[:2], frame=MAV.MAV_FRAME_GLOBAL, z=HOME[2]), *mission]
    with vehicle_and_gcs(flavour=flavour, time_factor=40.0) as (vehicle, gcs):
        assert gcs.upload(MISSION, mission).result == MAV.MAV_MISSION_ACCEPTED
        if flavour == "ardupilot":
            assert gcs.command(MAV.MAV_CMD_DO_SET_MODE, 1, 4) == MAV.MAV_RESULT_ACCEPTED
        assert gcs.command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1) == MAV.MAV_RESULT_ACCEPTED
        assert gcs.command(MAV.MAV_CMD_MISSION_START) == MAV.MAV_RESULT_ACCEPTED
        assert gcs.recv("MISSION_ITEM_REACHED", 5.0, lambda m: m.seq == 2) is not None
        assert gcs.command(MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH) == MAV.MAV_RESULT_ACCEPTED
        assert vehicle.wait_for(lambda s: not s.armed, 8.0)
        current = gcs.recv("MISSION_CURRENT", 3.0, lambda m: m.seq == kept)
        assert current is not None and vehicle.state.current_seq == kept


def test_the_command_line_sets_the_world_apart_from_the_firmware() -> None:
    import argparse

    from sitl_mock.cli import add_arguments, config_from_args

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    config = config_from_args(parser.parse_args(
        ["--autopilot", "ardupilot", "--home=47.4,8.5,500", "--battery", "-1", "--no-fix",
         "--wind", "8@270", "--max-airspeed", "15"]))
    assert config.flavour.value == "ardupilot" and config.home == (47.4, 8.5, 500.0)
    assert config.battery_percent is None and not config.gps_fix
    assert config.wind == (8.0, 270.0) and config.max_airspeed == 15.0
