"""Tests of the .plan writer/reader.

The layout written and read follows QGroundControl's own source (mavlink/qgroundcontrol):
src/MissionManager/PlanMasterController.cc (fileType/version/groundStation),
MissionController.cc (mission version 2, plannedHomePosition, firmwareType, vehicleType,
cruiseSpeed, hoverSpeed, doJumpId from 1 since home is sequence 0), MissionItem.cc and
SimpleMissionItem.cc (7 params, NaN saved as null, Altitude/AltitudeMode/AMSLAltAboveTerrain),
GeoFenceController.cc with QGCFencePolygon.cc/QGCMapPolygon.cc/QGCFenceCircle.cc (geoFence
version 2, polygons [[lat, lon]] with inclusion, circles), RallyPointController.cc
(rallyPoints version 2, [[lat, lon, alt]]), JsonHelper.cc (groundStation only has to be a
string). Reading is checked against MAVSDK's golden items in
cpp/src/mavsdk/plugins/mission_raw/mission_import_test.cpp (mavlink/MAVSDK).
"""

import asyncio
import json
import math
from dataclasses import replace
from pathlib import Path

import pytest
from pymavlink import mavutil
from shapely.geometry import Point, Polygon

from chaosmission.core.errors import ChaosmissionError, FieldError, PlanningError
from chaosmission.core.items import MissionBundle, MissionItem, same_items
from chaosmission.field.fence import fence_items, fence_polygons, rally_items
from chaosmission.field.projection import LocalFrame
from chaosmission.mission.build import MissionSettings, build_mission
from chaosmission.mission.qgc_plan import read_plan, write_plan

MAV = mavutil.mavlink
SAMPLES = Path(__file__).resolve().parents[2] / "shared" / "samples"
HOME = (47.3977507, 8.5456075, 488.93101752001763)
NAN = math.nan
REL, MISSION = MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV.MAV_FRAME_MISSION


def sample(name):
    path = SAMPLES / name
    if not path.exists():
        pytest.skip(f"sample {name} not available in {SAMPLES}")
    return path


def bundle_for(firmware):
    geofence = Polygon([(8.544, 47.396), (8.548, 47.396), (8.548, 47.4), (8.544, 47.4)])
    nofly = [Polygon([(8.5458, 47.3979), (8.5462, 47.3979), (8.546, 47.3982)])]
    mission = build_mission(
        [(47.3978, 8.5466), (47.3983, 8.5466), (47.3983, 8.5456)],
        HOME,
        MissionSettings(firmware=firmware),
    )
    return MissionBundle(
        mission=mission,
        fence=fence_items(geofence, nofly),
        rally=rally_items([(47.3985, 8.5450, 30.0)]),
        firmware=firmware,
        home=HOME,
    )


def assert_same_bundle(a, b):
    assert same_items(a.mission, b.mission)
    assert (a.fence, a.rally, a.firmware, a.home) == (b.fence, b.rally, b.firmware, b.home)


@pytest.mark.parametrize("firmware", ["px4", "ardupilot"])
def test_round_trip_gives_the_same_bundle(tmp_path, firmware):
    bundle = bundle_for(firmware)
    path = write_plan(bundle, tmp_path / "m.plan", cruise_speed=8, hover_speed=5)
    assert_same_bundle(read_plan(path), bundle)
    assert [p.name for p in tmp_path.iterdir()] == ["m.plan"]  # no temp file left over


@pytest.mark.parametrize(
    ("firmware", "autopilot"),
    [("px4", MAV.MAV_AUTOPILOT_PX4), ("ardupilot", MAV.MAV_AUTOPILOT_ARDUPILOTMEGA)],
)
def test_layout_matches_what_qgc_writes(tmp_path, firmware, autopilot):
    bundle = bundle_for(firmware)
    plan = json.loads(
        write_plan(bundle, tmp_path / "m.plan", cruise_speed=8, hover_speed=5).read_text()
    )
    assert (plan["fileType"], plan["version"]) == ("Plan", 1)
    assert isinstance(plan["groundStation"], str)
    mission = plan["mission"]
    assert mission["version"] == 2
    assert mission["firmwareType"] == autopilot
    assert mission["vehicleType"] == MAV.MAV_TYPE_QUADROTOR
    assert (mission["cruiseSpeed"], mission["hoverSpeed"]) == (8, 5)
    assert mission["plannedHomePosition"] == list(HOME)
    items = mission["items"]
    home_items = 1 if firmware == "ardupilot" else 0
    assert len(items) == len(bundle.mission) - home_items  # QGC re-adds home at upload
    assert [i["doJumpId"] for i in items] == list(range(1, len(items) + 1))
    assert all(i["type"] == "SimpleItem" and len(i["params"]) == 7 for i in items)
    takeoff, speed, waypoint = items[0], items[1], items[2]
    assert takeoff["command"] == MAV.MAV_CMD_NAV_TAKEOFF
    assert (takeoff["Altitude"], takeoff["AltitudeMode"], takeoff["AMSLAltAboveTerrain"]) == (
        40.0,
        1,
        None,
    )
    assert "Altitude" not in speed
    assert speed["params"] == [1, 8, -1, 0, 0, 0, 0]
    assert waypoint["params"][3] == (None if firmware == "px4" else 0)  # PX4 NaN yaw as null
    assert waypoint["params"][4:] == [47.3978, 8.5466, 40.0]
    fence = plan["geoFence"]
    assert fence["version"] == 2 and fence["circles"] == []
    assert [(p["inclusion"], len(p["polygon"]), p["version"]) for p in fence["polygons"]] == [
        (True, 4, 1),
        (False, 3, 1),
    ]
    assert fence["polygons"][0]["polygon"][0] == [47.396, 8.544]  # [lat, lon]
    assert plan["rallyPoints"] == {"version": 2, "points": [[47.3985, 8.545, 30.0]]}


def test_empty_fence_and_rally_are_still_written(tmp_path):
    bundle = MissionBundle(bundle_for("px4").mission, (), (), "px4", HOME)
    plan = json.loads(
        write_plan(bundle, tmp_path / "m.plan", cruise_speed=8, hover_speed=5).read_text()
    )
    assert plan["geoFence"] == {"version": 2, "polygons": [], "circles": []}
    assert plan["rallyPoints"] == {"version": 2, "points": []}


def mavsdk_reference_items():
    """create_reference_items() of MAVSDK's mission_import_test.cpp."""
    rows = [
        (REL, MAV.MAV_CMD_NAV_TAKEOFF, 15, 0, 0, NAN, 473977507, 85456075, 50),
        (REL, MAV.MAV_CMD_NAV_WAYPOINT, 0, 0, 0, NAN, 473977711, 85466122, 50),
        (MISSION, MAV.MAV_CMD_IMAGE_START_CAPTURE, 0, 0, 1, 0, 0, 0, 0),
        (REL, MAV.MAV_CMD_NAV_WAYPOINT, 0, 0, 0, NAN, 473982738, 85466053, 50),
        (REL, MAV.MAV_CMD_NAV_WAYPOINT, 0, 0, 0, NAN, 473982784, 85456082, 50),
        (MISSION, MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, 0, 0, 0, 0, 0),
    ]
    return [
        MissionItem(seq, frame, cmd, int(seq == 0), 1, p1, p2, p3, p4, x, y, z)
        for seq, (frame, cmd, p1, p2, p3, p4, x, y, z) in enumerate(rows)
    ]


def test_reads_mavsdk_sample_as_mavsdk_does():
    bundle = read_plan(sample("mavsdk_qgroundcontrol_sample.plan"))
    assert same_items(bundle.mission, mavsdk_reference_items())
    assert (bundle.fence, bundle.rally, bundle.firmware) == ((), (), "px4")
    assert bundle.home == HOME


def test_reads_survey_complex_item_flattened_as_mavsdk_does():
    bundle = read_plan(sample("mavsdk_qgroundcontrol_sample_with_survey.plan"))
    trig = (MISSION, MAV.MAV_CMD_DO_SET_CAM_TRIGG_DIST, 25, 0, 1, 0, 0, 0, 0)
    rows = [
        (MISSION, MAV.MAV_CMD_SET_CAMERA_MODE, 0, 2, NAN, NAN, 0, 0, NAN),
        (REL, MAV.MAV_CMD_NAV_WAYPOINT, 0, 0, 0, NAN, 473977060, 85463397, 50),
        trig,
        (REL, MAV.MAV_CMD_NAV_WAYPOINT, 0, 0, 0, NAN, 473977060, 85462068, 50),
        trig,
        (REL, MAV.MAV_CMD_NAV_WAYPOINT, 0, 0, 0, NAN, 473977060, 85457443, 50),
        (REL, MAV.MAV_CMD_NAV_WAYPOINT, 0, 0, 0, NAN, 473977060, 85456115, 50),
        (REL, MAV.MAV_CMD_NAV_WAYPOINT, 0, 0, 0, NAN, 473974811, 85456316, 50),
        (REL, MAV.MAV_CMD_NAV_WAYPOINT, 0, 0, 0, NAN, 473974811, 85457645, 50),
        trig,
        (REL, MAV.MAV_CMD_NAV_WAYPOINT, 0, 0, 0, NAN, 473974811, 85462092, 50),
        (REL, MAV.MAV_CMD_NAV_WAYPOINT, 0, 0, 0, NAN, 473974811, 85463421, 50),
        (MISSION, MAV.MAV_CMD_DO_SET_CAM_TRIGG_DIST, 0, 0, 1, 0, 0, 0, 0),
    ]
    expected = [
        MissionItem(seq, frame, cmd, int(seq == 0), 1, p1, p2, p3, p4, x, y, z)
        for seq, (frame, cmd, p1, p2, p3, p4, x, y, z) in enumerate(rows)
    ]
    assert same_items(bundle.mission, expected)


def test_ardupilot_plan_gets_home_as_item_zero(tmp_path):
    plan = json.loads(sample("mavsdk_qgroundcontrol_sample.plan").read_text())
    plan["mission"]["firmwareType"] = MAV.MAV_AUTOPILOT_ARDUPILOTMEGA
    path = tmp_path / "ardupilot.plan"
    path.write_text(json.dumps(plan))
    mission = read_plan(path).mission
    home = mission[0]
    assert (home.seq, home.frame, home.command, home.current) == (
        0,
        MAV.MAV_FRAME_GLOBAL,
        MAV.MAV_CMD_NAV_WAYPOINT,
        1,
    )
    assert (home.x, home.y, home.z) == (473977507, 85456075, HOME[2])
    # MAVSDK's golden list is the PX4 one shifted by one (it leaves `current` on the take-off;
    # we keep it on item 0, which both autopilots ignore on upload).
    shifted = [replace(i, seq=i.seq + 1, current=0) for i in mavsdk_reference_items()]
    assert same_items(mission[1:], shifted)


def test_reads_px4_fence_polygons_and_circle():
    bundle = read_plan(sample("px4_multicopter_mission_geofence_avoid.plan"))
    fence = bundle.fence
    assert [i.command for i in fence] == (
        [MAV.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION] * 4
        + [MAV.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION] * 4
        + [MAV.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION]
    )
    assert all(i.frame == MAV.MAV_FRAME_GLOBAL for i in fence)
    assert all(i.mission_type == MAV.MAV_MISSION_TYPE_FENCE for i in fence)
    assert [i.param1 for i in fence[:8]] == [4] * 8
    circle = fence[-1]
    assert (circle.x, circle.y) == (473953064, 85428678)
    assert circle.param1 == pytest.approx(111.05361447891983)
    inclusions, exclusions = fence_polygons(fence)
    assert len(inclusions) == 1 and len(exclusions) == 2
    frame = LocalFrame(circle.lon_deg, circle.lat_deg)
    disc = Point(0, 0).buffer(circle.param1, quad_segs=64)
    assert frame.geometry_to_local(exclusions[1]).covers(disc)  # conservative stand-in


def test_reads_qgc_plan_with_altitude_modes():
    mission = read_plan(sample("qgc_PX4SITL-PX4-MultiRotor.plan")).mission
    assert len(mission) == 11
    assert mission[3].frame == MAV.MAV_FRAME_GLOBAL and mission[3].z == 638.056
    assert mission[5].frame == MAV.MAV_FRAME_GLOBAL and math.isnan(mission[5].z)
    assert mission[2].command == MAV.MAV_CMD_DO_CHANGE_SPEED


def write_json(tmp_path, obj, name="bad.plan"):
    path = tmp_path / name
    path.write_text(obj if isinstance(obj, str) else json.dumps(obj))
    return path


def valid_plan(tmp_path):
    return json.loads(
        write_plan(bundle_for("px4"), tmp_path / "ok.plan", cruise_speed=8, hover_speed=5)
        .read_text()
    )


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda p: p.pop("geoFence"), "geoFence"),
        (lambda p: p.pop("rallyPoints"), "rallyPoints"),
        (lambda p: p.update(version=2), "version 2"),
        (lambda p: p["mission"].update(firmwareType=0), "firmwareType 0"),
        (lambda p: p["mission"]["items"][2]["params"].pop(), "mission item 2"),
        (lambda p: p["mission"]["items"][3].update(command="16"), "mission item 3"),
        (lambda p: p["mission"]["items"][1].update(type="Weird"), "mission item 1"),
        (
            lambda p: p["mission"]["items"].insert(
                1, {"type": "ComplexItem", "complexItemType": "StructureScan"}
            ),
            "mission item 1: ComplexItem 'StructureScan'",
        ),
        (lambda p: p["geoFence"]["polygons"][1].update(polygon=[[1, 2]]), "polygon 1"),
        (lambda p: p["rallyPoints"]["points"].append([1, 2]), "rally point 1"),
    ],
)
def test_bad_plans_give_one_line_errors_naming_file_and_item(tmp_path, mutate, message):
    plan = valid_plan(tmp_path)
    mutate(plan)
    path = write_json(tmp_path, plan)
    with pytest.raises(FieldError) as err:
        read_plan(path)
    text = str(err.value)
    assert "\n" not in text and str(path) in text and message in text


def test_not_json_and_missing_file(tmp_path):
    with pytest.raises(FieldError, match="line 1 column"):
        read_plan(write_json(tmp_path, "{nope"))
    with pytest.raises(FieldError, match="cannot read"):
        read_plan(tmp_path / "missing.plan")


def test_unwritable_bundle_leaves_no_file(tmp_path):
    good = bundle_for("px4")
    bad_item = replace(good.mission[2], param2=math.inf)
    bad = MissionBundle((*good.mission[:2], bad_item, *good.mission[3:]), (), (), "px4", HOME)
    with pytest.raises(PlanningError, match="mission item 2"):
        write_plan(bad, tmp_path / "m.plan", cruise_speed=8, hover_speed=5)
    headless = MissionBundle(good.mission, (), (), "ardupilot", HOME)  # no home item 0
    with pytest.raises(ChaosmissionError, match="home item"):
        write_plan(headless, tmp_path / "m.plan", cruise_speed=8, hover_speed=5)
    assert list(tmp_path.iterdir()) == []


def mavsdk_import(path, firmware):
    """Import ``path`` with MAVSDK's own .plan importer (needs a vehicle: the sitl_mock)."""
    sitl_mock = pytest.importorskip("sitl_mock")
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync

    async def run():
        port = sitl_mock.free_udp_port()
        config = sitl_mock.VehicleConfig(url=f"udpout:127.0.0.1:{port}", flavour=firmware,
                                         home=HOME)
        with sitl_mock.MockVehicle(config):
            mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
            try:
                await mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
                system = await mavsdk.first_autopilot(timeout_s=5)
                assert system is not None
                raw = MissionRawAsync(system)
                try:
                    return await raw.import_qgroundcontrol_mission(str(path))
                finally:
                    raw.destroy()
            finally:
                mavsdk.destroy()

    data = asyncio.run(asyncio.wait_for(run(), 20))
    return [
        tuple(
            [MissionItem(i.seq, i.frame, i.command, i.current, i.autocontinue, i.param1,
                         i.param2, i.param3, i.param4, i.x, i.y, i.z, i.mission_type)
             for i in items]
        )
        for items in (data.mission_items, data.geofence_items, data.rally_items)
    ]


@pytest.mark.parametrize("firmware", ["px4", "ardupilot"])
def test_mavsdk_imports_our_plan_as_our_items(tmp_path, firmware):
    bundle = bundle_for(firmware)
    path = write_plan(bundle, tmp_path / "m.plan", cruise_speed=8, hover_speed=5)
    mission, fence, rally = mavsdk_import(path, firmware)
    assert same_items(fence, bundle.fence) and same_items(rally, bundle.rally)
    if firmware == "px4":
        assert same_items(mission, bundle.mission)
        return
    # MAVSDK builds ArduPilot's home item its own way (MAV_FRAME_GLOBAL_INT, float32 AMSL
    # altitude, `current` left on the take-off); the rest is item for item ours.
    home, ours_home = mission[0], bundle.mission[0]
    assert (home.command, home.x, home.y) == (ours_home.command, ours_home.x, ours_home.y)
    assert home.z == pytest.approx(ours_home.z)
    assert same_items([replace(i, current=0) for i in mission[1:]],
                      [replace(i, current=0) for i in bundle.mission[1:]])


@pytest.mark.parametrize("firmware", ["px4", "ardupilot"])
def test_planned_home_is_the_take_off_item_s_position_to_the_digit(tmp_path, firmware):
    """QGroundControl draws Launch and Takeoff as one marker only when they are equal."""
    from chaosmission.cli.main import main

    out = tmp_path / "o"
    field = Path(__file__).resolve().parents[1] / "missions" / "farm.geojson"
    assert main(["plan", str(field), "--out", str(out), "--seed", "5", "--n1", "40",
                 "--until-coverage", "0.3", "--firmware", firmware, "--quiet"]) == 0
    plan = json.loads((out / "sortie-01.plan").read_text())
    takeoff = next(i for i in plan["mission"]["items"]
                   if i["command"] == MAV.MAV_CMD_NAV_TAKEOFF)
    home = plan["mission"]["plannedHomePosition"]
    assert home[:2] == takeoff["params"][4:6]
    assert read_plan(out / "sortie-01.plan").home == tuple(home)
