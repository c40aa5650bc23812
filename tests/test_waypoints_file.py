import math
from pathlib import Path

import pytest
from pymavlink import mavutil, mavwp

from chaosmission.core.errors import FieldError
from chaosmission.core.items import MissionBundle, MissionItem, degrees_to_e7, same_items
from chaosmission.mission.build import MissionSettings, build_mission
from chaosmission.mission.waypoints_file import read_waypoints, write_waypoints

MAV = mavutil.mavlink
SAMPLES = Path(__file__).resolve().parents[2] / "shared" / "samples"
HOME = (-35.3628811, 149.1652221, 584.09)
WAYPOINTS = [(-35.36465211, 149.16350123), (-35.3653612, 149.1639951), (-35.3646521, 149.1645)]


def sample(name):
    path = SAMPLES / name
    if not path.exists():
        pytest.skip(f"sample {name} not available in {SAMPLES}")
    return path


def bundle_for(firmware, end="land"):
    settings = MissionSettings(firmware=firmware, end=end, speed_m_s=7.25)
    return MissionBundle(build_mission(WAYPOINTS, HOME, settings), (), (), firmware, HOME)


@pytest.mark.parametrize("firmware", ["px4", "ardupilot"])
@pytest.mark.parametrize("end", ["land", "rtl"])
def test_round_trip(tmp_path, firmware, end):
    bundle = bundle_for(firmware, end)
    path = write_waypoints(bundle, tmp_path / "m.waypoints")
    assert same_items(read_waypoints(path, firmware), bundle.mission)


@pytest.mark.parametrize("firmware", ["px4", "ardupilot"])
def test_file_layout(tmp_path, firmware):
    bundle = bundle_for(firmware)
    data = write_waypoints(bundle, tmp_path / "m.waypoints").read_bytes()
    assert b"\r" not in data and data.endswith(b"\n")
    header, *lines = data.decode().splitlines()
    assert header == "QGC WPL 110"
    rows = [line.split("\t") for line in lines]
    assert all(len(row) == 12 for row in rows)
    assert [int(row[0]) for row in rows] == list(range(len(rows)))
    home = rows[0]
    assert home[1:4] == ["1", str(MAV.MAV_FRAME_GLOBAL), str(MAV.MAV_CMD_NAV_WAYPOINT)]
    assert home[8:11] == ["-35.3628811", "149.1652221", "584.09"]
    assert len(rows) == len(bundle.mission) + (1 if firmware == "px4" else 0)
    assert rows[3][8:10] == ["-35.3646521", "149.1635012"]  # 1e-7 degree exact, not 8 digits
    if firmware == "ardupilot":
        assert "nan" not in data.decode()  # Mission Planner rejects "nan"


def test_nan_in_ignored_params_written_as_zero(tmp_path):
    rtl = MissionItem(0, MAV.MAV_FRAME_MISSION, MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH, 1, 1,
                      math.nan, math.nan, math.nan, math.nan, 0, 0, math.nan)
    bundle = MissionBundle((rtl,), (), (), "px4", HOME)
    line = write_waypoints(bundle, tmp_path / "m.waypoints").read_text().splitlines()[2]
    assert line.split("\t")[4:11] == ["0", "0", "0", "0", "0", "0", "0"]


@pytest.mark.parametrize("firmware", ["px4", "ardupilot"])
def test_pymavlink_loads_the_same_items(tmp_path, firmware):
    bundle = bundle_for(firmware)
    path = write_waypoints(bundle, tmp_path / "m.waypoints")
    loader = mavwp.MAVWPLoader()
    offset = 1 if firmware == "px4" else 0
    assert loader.load(str(path)) == len(bundle.mission) + offset
    for item in bundle.mission:
        wp = loader.wp(item.seq + offset)
        assert (wp.seq, wp.frame, wp.command, wp.autocontinue) == (
            item.seq + offset, item.frame, item.command, item.autocontinue)
        for ours, theirs in zip((item.param1, item.param2, item.param3, item.param4, item.z),
                                (wp.param1, wp.param2, wp.param3, wp.param4, wp.z), strict=True):
            assert (math.isnan(ours) and math.isnan(theirs)) or ours == pytest.approx(theirs)
        if item.frame != MAV.MAV_FRAME_MISSION:
            assert (degrees_to_e7(wp.x), degrees_to_e7(wp.y)) == (item.x, item.y)


def test_reads_mission_planner_sample():
    path = sample("qgc_MissionPlanner.waypoints")
    ardupilot = read_waypoints(path, "ardupilot")
    assert len(ardupilot) == 6
    assert (ardupilot[0].frame, ardupilot[0].x, ardupilot[0].y, ardupilot[0].z) == (
        MAV.MAV_FRAME_GLOBAL, 476604590, -1221031670, 5.21)
    px4 = read_waypoints(path, "px4")
    assert len(px4) == 5 and px4[0].current == 1 and px4[0].seq == 0
    assert (px4[0].frame, px4[0].x, px4[0].y, px4[0].z) == (
        MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT, 476612980, -1221032740, 100.0)


def test_reads_crlf_ardupilot_sample():
    path = sample("ardupilot_copter_mission.txt")
    assert b"\r\n" in path.read_bytes()
    items = read_waypoints(path, "ardupilot")
    assert len(items) == 13
    assert items[1].command == MAV.MAV_CMD_NAV_TAKEOFF and items[1].z == 20
    jump = items[10]
    assert (jump.command, jump.param1, jump.param2) == (MAV.MAV_CMD_DO_JUMP, 8, 1)
    assert (items[3].command, items[3].param1, items[3].x) == (115, 640, 0)
    assert items[-1].command == MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("QGC WPL 100\n", "line 1"),
        ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\n", "line 2: 11 columns"),
        ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\tx\t1\t2\t3\t1\n", "line 2: column 8"),
        ("QGC WPL 110\n1\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\t1\n", "line 2: INDEX 1"),
        (
            "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\t1\n"
            "1\t0\t3\t16.5\t0\t0\t0\t0\t1\t2\t3\t1\n",
            "line 3: COMMAND",
        ),
    ],
)
def test_bad_files_name_file_and_line(tmp_path, text, message):
    path = tmp_path / "bad.waypoints"
    path.write_text(text)
    with pytest.raises(FieldError, match=message) as err:
        read_waypoints(path, "ardupilot")
    assert str(path) in str(err.value)
