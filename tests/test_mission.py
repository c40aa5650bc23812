import math
from dataclasses import replace

import pytest
from pymavlink import mavutil

from chaosmission.core.errors import PlanningError
from chaosmission.core.items import degrees_to_e7, item_key, mission_positions, same_items
from chaosmission.mission.build import MissionSettings, build_mission, count_items

MAV = mavutil.mavlink
HOME = (47.3977507, 8.5456075, 488.9)
WAYPOINTS = [(47.39777106, 8.5466122), (47.39827377, 8.54660532), (47.39827842, 8.54560824)]


def commands(items):
    return [item.command for item in items]


def test_px4_land_sortie_items_in_order():
    items = build_mission(WAYPOINTS, HOME, MissionSettings(altitude_m=35, speed_m_s=6))
    assert commands(items) == [
        MAV.MAV_CMD_NAV_TAKEOFF,
        MAV.MAV_CMD_DO_CHANGE_SPEED,
        *[MAV.MAV_CMD_NAV_WAYPOINT] * 3,
        MAV.MAV_CMD_NAV_LAND,
    ]
    assert [item.seq for item in items] == list(range(len(items)))
    assert [item.current for item in items] == [1] + [0] * (len(items) - 1)
    assert all(item.autocontinue == 1 for item in items)
    takeoff, speed, *wps, land = items
    assert (takeoff.x, takeoff.y, takeoff.z) == (degrees_to_e7(HOME[0]), degrees_to_e7(HOME[1]), 35)
    assert takeoff.frame == MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT
    assert (speed.param1, speed.param2, speed.param3) == (MAV.SPEED_TYPE_GROUNDSPEED, 6, -1)
    assert speed.frame == MAV.MAV_FRAME_MISSION
    for item, (lat, lon) in zip(wps, WAYPOINTS, strict=True):
        assert (item.x, item.y, item.z) == (degrees_to_e7(lat), degrees_to_e7(lon), 35)
        assert item.frame == MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT
        assert math.isnan(item.param4)  # PX4: keep heading mode
    assert (land.x, land.y, land.z) == (takeoff.x, takeoff.y, 0)


def test_ardupilot_home_is_item_zero_and_no_nan():
    items = build_mission(WAYPOINTS, HOME, MissionSettings(firmware="ardupilot"))
    home = items[0]
    assert (home.command, home.frame, home.current) == (
        MAV.MAV_CMD_NAV_WAYPOINT,
        MAV.MAV_FRAME_GLOBAL,
        1,
    )
    assert (home.x, home.y, home.z) == (degrees_to_e7(HOME[0]), degrees_to_e7(HOME[1]), 488.9)
    assert items[1].command == MAV.MAV_CMD_NAV_TAKEOFF and items[1].current == 0
    assert not any(math.isnan(v) for item in items for v in item_key(item) if isinstance(v, float))
    assert "nan" not in [v for item in items for v in item_key(item)]


@pytest.mark.parametrize("firmware", ["px4", "ardupilot"])
def test_end_actions(firmware):
    rtl = build_mission(WAYPOINTS, HOME, MissionSettings(end="rtl", firmware=firmware))
    assert rtl[-1].command == MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH
    assert rtl[-1].frame == MAV.MAV_FRAME_MISSION
    loiter = build_mission(WAYPOINTS, HOME, MissionSettings(end="loiter", firmware=firmware))
    assert loiter[-1].command == MAV.MAV_CMD_NAV_LOITER_UNLIM
    assert (loiter[-1].x, loiter[-1].y) == (loiter[-2].x, loiter[-2].y)
    assert loiter[-1].z == 40


PAYLOADS = [{}, {"video": True}, {"gimbal_pitch_deg": -90.0}, {"heading": "track"},
            {"heading": 45.0, "video": True, "gimbal_pitch_deg": -30.0}]


@pytest.mark.parametrize("firmware", ["px4", "ardupilot"])
@pytest.mark.parametrize("end", ["land", "rtl", "loiter"])
@pytest.mark.parametrize("n", [1, 7])
@pytest.mark.parametrize("payload", PAYLOADS)
def test_count_items_matches_build(firmware, end, n, payload):
    settings = MissionSettings(end=end, firmware=firmware, **payload)
    assert count_items(n, settings) == len(build_mission(WAYPOINTS[:1] * n, HOME, settings))


@pytest.mark.parametrize("firmware", ["px4", "ardupilot"])
@pytest.mark.parametrize("end", ["land", "rtl", "loiter"])
def test_video_runs_from_after_take_off_to_before_the_end(firmware, end):
    items = build_mission(WAYPOINTS, HOME, MissionSettings(firmware=firmware, end=end,
                                                           video=True, gimbal_pitch_deg=-90.0))
    names = commands(items)
    takeoff = names.index(MAV.MAV_CMD_NAV_TAKEOFF)
    assert names[takeoff + 1:takeoff + 4] == [MAV.MAV_CMD_DO_CHANGE_SPEED,
                                              MAV.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
                                              MAV.MAV_CMD_VIDEO_START_CAPTURE]
    assert names[-2] == MAV.MAV_CMD_VIDEO_STOP_CAPTURE
    assert names.count(MAV.MAV_CMD_VIDEO_START_CAPTURE) == 1
    payload = [i for i in items if i.command in (MAV.MAV_CMD_VIDEO_START_CAPTURE,
                                                 MAV.MAV_CMD_VIDEO_STOP_CAPTURE,
                                                 MAV.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW)]
    assert all(i.frame == MAV.MAV_FRAME_MISSION and (i.x, i.y, i.z) == (0, 0, 0)
               for i in payload)


def test_gimbal_pitch_is_whole_degrees_for_ardupilot_and_as_given_for_px4():
    def gimbal(firmware):
        items = build_mission(WAYPOINTS, HOME, MissionSettings(firmware=firmware,
                                                               gimbal_pitch_deg=-45.4))
        return next(i for i in items if i.command == MAV.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW)

    ap, px4 = gimbal("ardupilot"), gimbal("px4")
    assert (ap.param1, ap.param2, ap.param3, ap.param4) == (-45.0, 0.0, 0.0, 0.0)
    assert px4.param1 == -45.4 and px4.param2 == 0.0
    assert math.isnan(px4.param3) and math.isnan(px4.param4)


def _bearing(a, b):
    east = (b[1] - a[1]) * math.cos(math.radians((a[0] + b[0]) / 2))
    return math.degrees(math.atan2(east, b[0] - a[0])) % 360


def test_track_heading_is_each_leg_s_direction():
    legs = list(zip([HOME[:2], *WAYPOINTS[:-1]], WAYPOINTS, strict=True))
    px4 = build_mission(WAYPOINTS, HOME, MissionSettings(heading="track"))
    yaws = [i.param4 for i in px4 if i.command == MAV.MAV_CMD_NAV_WAYPOINT]
    assert yaws == pytest.approx([_bearing(a, b) for a, b in legs], abs=0.5)  # PX4-kept
    assert MAV.MAV_CMD_CONDITION_YAW not in commands(px4)
    ap = build_mission(WAYPOINTS, HOME, MissionSettings(heading="track", firmware="ardupilot"))
    names = commands(ap)
    for k, item in enumerate(ap):
        if item.command == MAV.MAV_CMD_NAV_WAYPOINT and k > 0:  # item 0 is home
            assert item.param4 == 0.0 and names[k + 1] == MAV.MAV_CMD_CONDITION_YAW
    yaws = [i.param1 for i in ap if i.command == MAV.MAV_CMD_CONDITION_YAW]
    assert yaws == pytest.approx([_bearing(a, b) for a, b in legs], abs=0.006)
    fixed = build_mission(WAYPOINTS, HOME, MissionSettings(heading=90.0, firmware="ardupilot"))
    assert {i.param1 for i in fixed if i.command == MAV.MAV_CMD_CONDITION_YAW} == {90.0}


def test_px4_yaw_is_a_value_px4_hands_back_unchanged():
    """PX4 stores a waypoint's yaw as float radians and sends back float degrees of them."""
    import numpy as np

    from chaosmission.mission.build import px4_kept_yaw

    f32 = np.float32
    for degrees in np.arange(0.0, 360.0, 0.37):
        kept = f32(px4_kept_yaw(float(degrees)))
        back = f32(f32(kept * (f32(math.pi) / f32(180))) * (f32(180) / f32(math.pi)))
        assert back == kept
        assert abs((float(kept) - degrees + 180) % 360 - 180) <= 0.5


@pytest.mark.parametrize("firmware", ["px4", "ardupilot"])
def test_mission_positions_is_the_flown_route(firmware):
    home = (degrees_to_e7(HOME[0]) / 1e7, degrees_to_e7(HOME[1]) / 1e7)
    land = build_mission(WAYPOINTS, HOME, MissionSettings(firmware=firmware))
    route = tuple((degrees_to_e7(lat) / 1e7, degrees_to_e7(lon) / 1e7) for lat, lon in WAYPOINTS)
    assert mission_positions(land) == (home, *route, home)
    rtl = build_mission(WAYPOINTS, HOME, MissionSettings(end="rtl", firmware=firmware))
    assert mission_positions(rtl) == (home, *route)


def test_default_altitude_below_common_120m_ceiling():
    assert 0 < MissionSettings().altitude_m < 120


@pytest.mark.parametrize(
    "kwargs", [{"firmware": "apm"}, {"end": "crash"}, {"altitude_m": -5}, {"speed_m_s": 0}]
)
def test_bad_settings_are_user_errors(kwargs):
    with pytest.raises(PlanningError):
        MissionSettings(**kwargs)


def test_no_waypoints_is_a_user_error():
    with pytest.raises(PlanningError, match="no waypoints"):
        build_mission([], HOME, MissionSettings())


def test_same_items_treats_nan_as_equal():
    a = build_mission(WAYPOINTS, HOME, MissionSettings())
    # the same items as read from a file: equal values, but distinct NaN objects
    b = tuple(replace(i, param4=float("nan")) if math.isnan(i.param4) else i for i in a)
    assert a != b  # dataclass == fails on NaN yaw: the reason same_items exists
    assert same_items(a, b)
    assert not same_items(a, a[:-1])
