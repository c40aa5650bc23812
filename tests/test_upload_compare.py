"""Read-back comparison and error plumbing of chaosmission.vehicle.session (no vehicle needed)."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.mission_raw import MissionItem as RawItem
from pymavlink import mavutil

from chaosmission.core import errors
from chaosmission.core.errors import ChaosmissionError, ReadbackMismatch
from chaosmission.core.items import MissionBundle, MissionItem
from chaosmission.vehicle.mavsdk_timeout import set_link_timeout
from chaosmission.vehicle.transfer import (
    Stage,
    bundle_stages,
    compare_readback,
    describe_mission_result,
    from_raw_item,
    to_raw_item,
)

MAV = mavutil.mavlink
URL = "udpin://127.0.0.1:1"


def waypoint(seq: int, **changes: object) -> MissionItem:
    item = MissionItem(
        seq=seq, frame=MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT, command=MAV.MAV_CMD_NAV_WAYPOINT,
        current=0, autocontinue=1, param1=0.0, param2=0.1, param3=0.0, param4=math.nan,
        x=473977418 + seq, y=85455938, z=40.0,
    )  # fmt: skip
    return replace(item, **changes)


def mission(n: int) -> Stage:
    return Stage("mission", MAV.MAV_MISSION_TYPE_MISSION, tuple(waypoint(i) for i in range(n)))


def wire(item: MissionItem) -> MissionItem:
    """What comes back from MAVSDK: float32 params and altitude."""
    return from_raw_item(RawItem.from_c_struct(to_raw_item(item).to_c_struct()))


def test_identical_readback_passes_with_float32_nan_and_int_frame_synonym() -> None:
    stage = mission(3)
    received = [wire(item) for item in stage.items]
    received[1] = replace(received[1], frame=MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, current=1)
    assert received[0].param2 != 0.1  # float32 on the wire
    compare_readback(stage, received, "px4", URL)


@pytest.mark.parametrize(
    ("change", "field_name"),
    [
        ({"param2": 0.2}, "param2"),
        ({"param4": 0.0}, "param4"),
        ({"x": 473977418 + 1 + 1}, "latitude"),
        ({"z": 40.02}, "altitude"),
        ({"command": MAV.MAV_CMD_NAV_LOITER_UNLIM}, "command"),
    ],
)
def test_mismatch_names_item_and_field(change: dict[str, object], field_name: str) -> None:
    stage = mission(3)
    received = [wire(item) for item in stage.items]
    received[1] = replace(received[1], **change)
    with pytest.raises(ReadbackMismatch, match=rf"mission item 1 differs: {field_name}"):
        compare_readback(stage, received, "px4", URL)


def test_altitude_within_one_centimetre_matches() -> None:
    stage = mission(1)
    compare_readback(stage, [replace(wire(stage.items[0]), z=40.009)], "px4", URL)


def test_missing_items_are_a_mismatch() -> None:
    stage = mission(3)
    with pytest.raises(ReadbackMismatch, match="holds 2 mission items, 3 were sent"):
        compare_readback(stage, [wire(item) for item in stage.items[:2]], "px4", URL)


def test_ardupilot_home_slot_takes_the_vehicles_position_but_not_another_command() -> None:
    home = waypoint(0, frame=MAV.MAV_FRAME_GLOBAL, z=488.0)
    stage = Stage("mission", MAV.MAV_MISSION_TYPE_MISSION, (home, waypoint(1)))
    moved_home = replace(wire(home), x=home.x + 500, y=home.y - 70, z=501.3)
    compare_readback(stage, [moved_home, wire(stage.items[1])], "ardupilot", URL)
    with pytest.raises(ReadbackMismatch, match="item 0"):
        compare_readback(stage, [moved_home, wire(stage.items[1])], "px4", URL)
    takeoff = replace(moved_home, command=MAV.MAV_CMD_NAV_TAKEOFF)
    with pytest.raises(ReadbackMismatch, match="item 0 differs: command"):
        compare_readback(stage, [takeoff, wire(stage.items[1])], "ardupilot", URL)


def test_stages_mark_only_item_zero_current() -> None:
    fence = tuple(
        replace(waypoint(i), command=MAV.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                mission_type=MAV.MAV_MISSION_TYPE_FENCE, current=1)
        for i in range(4)
    )  # fmt: skip
    bundle = MissionBundle(mission(3).items, fence, (), "px4", (47.0, 8.0, 400.0))
    stages = bundle_stages(bundle)
    assert [s.noun for s in stages] == ["mission", "geofence", "rally points"]
    for stage in stages[:2]:
        assert [item.current for item in stage.items] == [1] + [0] * (len(stage.items) - 1)


def test_mission_result_in_words() -> None:
    assert describe_mission_result(MAV.MAV_MISSION_NO_SPACE).startswith("MAV_MISSION_NO_SPACE (")
    assert "MAV_MISSION_ERROR" in describe_mission_result(MAV.MAV_MISSION_ERROR)


def test_link_error_classes_have_distinct_exit_codes() -> None:
    classes = [
        errors.ConnectionFailed, errors.NoVehicle, errors.VehicleMismatch,
        errors.MissionRejected, errors.LinkTimeout, errors.LinkLost,
        errors.ReadbackMismatch, errors.FlightFailed,
    ]  # fmt: skip
    codes = [cls.exit_code for cls in classes]
    assert len(set(codes)) == len(codes)
    assert {errors.FieldError.exit_code, errors.SafetyViolation.exit_code}.isdisjoint(codes)


def test_link_timeout_setter_reaches_the_c_library_and_rejects_nonsense() -> None:
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        set_link_timeout(mavsdk, 2.5)
        for bad in (0.0, -1.0, math.nan):
            with pytest.raises(ChaosmissionError, match="--timeout-s"):
                set_link_timeout(mavsdk, bad)
    finally:
        mavsdk.destroy()


def test_ardupilot_hands_back_frameless_items_in_frame_0_and_nav_land_param4_as_its_sign() -> None:
    """AP_Mission::mission_cmd_to_mavlink_int(): no stored location, no frame; NAV_LAND keeps
    only loiter_ccw (param4 < 0) and sends back -1 or 1."""
    speed = replace(waypoint(1), command=MAV.MAV_CMD_DO_CHANGE_SPEED,
                    frame=MAV.MAV_FRAME_MISSION, x=0, y=0, z=0.0, param2=8.0)
    land = replace(waypoint(2), command=MAV.MAV_CMD_NAV_LAND, param4=0.0, z=0.0)
    stage = Stage("mission", MAV.MAV_MISSION_TYPE_MISSION, (waypoint(0), speed, land))
    ardupilot = [wire(stage.items[0]), replace(wire(speed), frame=MAV.MAV_FRAME_GLOBAL),
                 replace(wire(land), param4=1.0)]
    compare_readback(stage, ardupilot, "ardupilot", URL)
    with pytest.raises(ReadbackMismatch, match="mission item 1 differs: frame is 0"):
        compare_readback(stage, ardupilot, "px4", URL)
    with pytest.raises(ReadbackMismatch, match="item 2 differs: param4 is -1.0"):
        compare_readback(stage, [*ardupilot[:2], replace(wire(land), param4=-1.0)],
                         "ardupilot", URL)
    # A positional item's frame is never excused, nor is its position.
    with pytest.raises(ReadbackMismatch, match="item 0 differs: frame is 0"):
        compare_readback(stage, [replace(ardupilot[0], frame=MAV.MAV_FRAME_GLOBAL),
                                 *ardupilot[1:]], "ardupilot", URL)
    with pytest.raises(ReadbackMismatch, match="item 2 differs: latitude"):
        compare_readback(stage, [*ardupilot[:2], replace(ardupilot[2], x=land.x + 1)],
                         "ardupilot", URL)


def test_px4_hands_back_fence_and_rally_items_in_the_int_frames() -> None:
    vertex = replace(waypoint(0), command=MAV.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                     mission_type=MAV.MAV_MISSION_TYPE_FENCE, param1=3.0, param4=0.0)
    stage = Stage("geofence", MAV.MAV_MISSION_TYPE_FENCE, (vertex,))
    back = replace(wire(vertex), frame=MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, current=1)
    compare_readback(stage, [back], "px4", URL)
    with pytest.raises(ReadbackMismatch, match="frame"):
        compare_readback(stage, [replace(back, frame=MAV.MAV_FRAME_MISSION)], "px4", URL)
