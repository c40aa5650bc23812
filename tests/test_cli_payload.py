"""Camera, gimbal, video and heading through the CLI: the swath a camera sees, the items in
the sortie files, their count against --max-items, and their upload to the mock vehicle."""

from __future__ import annotations

import json
import math

import pytest

from chaosmission.cli.main import main
from chaosmission.core.items import MAV
from chaosmission.mission.qgc_plan import read_plan
from tests.conftest import MISSIONS

FARM = str(MISSIONS / "farm.geojson")
#: A third of a pass: the camera's items and swath do not need a complete one.
QUICK = ["--seed", "5", "--n1", "60", "--no-predictability", "--until-coverage", "0.3"]


def _plan(tmp_path, *options, name="o"):
    out = tmp_path / name
    code = main(["plan", FARM, "--out", str(out), *QUICK, *options])
    return code, out


def test_the_swath_is_what_the_camera_sees_from_the_altitude(tmp_path, capsys):
    code, out = _plan(tmp_path, "--camera-fov-deg", "60", "--altitude-m", "40")
    assert code == 0
    seen = math.floor(200 * 40 * math.tan(math.radians(30))) / 100  # 46.18 m
    assert json.loads((out / "report.json").read_text())["swath_m"] == seen == 46.18
    assert ("swath 46.18 m: what a camera of 60 degrees pointing straight down sees across "
            "the track from 40 m above the take-off point") in capsys.readouterr().out


def test_a_swath_wider_than_the_camera_sees_is_refused(tmp_path, capsys):
    code, out = _plan(tmp_path, "--camera-fov-deg", "60", "--altitude-m", "40",
                      "--swath-m", "50")
    assert code == 2 and not out.exists()
    assert capsys.readouterr().err.splitlines()[-1] == (
        "chaosmission: --swath-m 50 is wider than the 46.2 m a camera of 60 degrees "
        "(--camera-fov-deg) pointing straight down sees across the track from 40 m")


def test_a_narrower_swath_is_kept(tmp_path, capsys):
    code, out = _plan(tmp_path, "--camera-fov-deg", "60", "--swath-m", "30")
    assert code == 0 and json.loads((out / "report.json").read_text())["swath_m"] == 30


@pytest.mark.parametrize(("options", "note"), [
    (["--gimbal-pitch-deg", "-45"],
     "the camera points at -45 degrees, not straight down (-90): the swath is not derived from "
     "--camera-fov-deg; the coverage figures use a 10 m swath (--swath-m)"),
    (["--heading", "30", "--swath-m", "12"],
     "with a fixed --heading the camera's width lies across the track only where the track "
     "runs across that heading: the swath is not derived from --camera-fov-deg; the coverage "
     "figures use a 12 m swath (--swath-m)"),
])
def test_an_oblique_or_fixed_camera_does_not_derive_the_swath_and_says_so(
        tmp_path, capsys, options, note):
    code, out = _plan(tmp_path, "--camera-fov-deg", "60", *options)
    assert code == 0
    assert note in capsys.readouterr().out.splitlines()
    report = json.loads((out / "report.json").read_text())
    assert report["swath_m"] == (12 if "12" in options else 10)


def _commands(path):
    return [item.command for item in read_plan(path).mission]


def test_sortie_files_carry_gimbal_video_and_heading(tmp_path):
    code, out = _plan(tmp_path, "--video", "--gimbal-pitch-deg", "-90", "--heading", "track",
                      "--firmware", "ardupilot")
    assert code == 0
    report = json.loads((out / "report.json").read_text())
    assert report["mission"] | {"video": True, "gimbal_pitch_deg": -90.0,
                                "heading": "track"} == report["mission"]
    for sortie in report["sorties"]:
        plan = out / f"{sortie['file']}.plan"
        names = _commands(plan)
        assert len(names) == sortie["items"]
        assert names.count(MAV.MAV_CMD_CONDITION_YAW) == sortie["waypoints"]
        assert names[-2:] == [MAV.MAV_CMD_VIDEO_STOP_CAPTURE, MAV.MAV_CMD_NAV_LAND]
        text = (out / f"{sortie['file']}.waypoints").read_text()
        assert f"\t{MAV.MAV_CMD_VIDEO_START_CAPTURE}\t" in text


def test_yaw_items_count_against_max_items(tmp_path):
    limit = ["--max-items", "40", "--endurance-min", "60", "--firmware", "ardupilot"]
    code, plain = _plan(tmp_path, *limit, name="plain")
    assert code == 0
    code, headed = _plan(tmp_path, *limit, "--heading", "track", name="headed")
    assert code == 0
    plain_sorties = json.loads((plain / "report.json").read_text())["sorties"]
    headed_sorties = json.loads((headed / "report.json").read_text())["sorties"]
    assert all(s["items"] <= 40 for s in headed_sorties)
    assert all(s["items"] == 2 * s["waypoints"] + 4 for s in headed_sorties)
    assert len(headed_sorties) > len(plain_sorties)


@pytest.mark.parametrize("firmware", ["px4", "ardupilot"])
def test_payload_items_upload_and_read_back_on_the_mock(tmp_path, capsys, firmware):
    code, out = _plan(tmp_path, "--video", "--gimbal-pitch-deg", "-90", "--heading", "track",
                      "--camera-fov-deg", "60", "--firmware", firmware, "--quiet")
    assert code == 0
    extra = ["--set-params"] if firmware == "ardupilot" else []
    assert main(["upload", str(out), "--sim", "--quiet", *extra]) == 0
    assert "read back identical" in capsys.readouterr().out.splitlines()[-1]
