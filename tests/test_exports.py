"""`chaosmission plan` writes every sortie's files, a report with the sorties, and nothing
unsafe; the fence is fitted to the vehicle before planning."""

from __future__ import annotations

import json

import pytest
import shapely

from chaosmission.cli.main import main
from chaosmission.core.errors import SafetyViolation
from chaosmission.core.items import MAV, mission_positions
from chaosmission.field.fence import fence_item_count
from chaosmission.field.reader import load_field
from chaosmission.mission.exports import fit_field_for_vehicle
from chaosmission.mission.qgc_plan import read_plan
from chaosmission.mission.sortie_geojson import read_sortie_geojson
from chaosmission.mission.waypoints_file import read_waypoints
from chaosmission.planning.pipeline import Plan
from tests.conftest import MISSIONS

FARM = str(MISSIONS / "farm.geojson")


@pytest.fixture(scope="module")
def farm_folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("plans") / "farm"
    assert main(["plan", FARM, "--out", str(out), "--seed", "21", "--endurance-min", "12",
                 "--until-coverage", "0.6"]) == 0
    return out


def test_every_sortie_gets_its_plan_waypoints_and_geojson(farm_folder):
    report = json.loads((farm_folder / "report.json").read_text())
    sorties = report["sorties"]
    assert len(sorties) >= 2
    names = {p.name for p in farm_folder.iterdir()}
    assert {"preview.png", "report.json", "path.geojson"} <= names
    for entry in sorties:
        stem = f"sortie-{entry['sortie']:02d}"
        assert entry["file"] == stem
        bundle = read_plan(farm_folder / f"{stem}.plan")
        assert len(bundle.mission) == entry["items"] <= report["patrol"]["max_items"]
        assert bundle.mission[0].command == MAV.MAV_CMD_NAV_TAKEOFF
        assert bundle.mission[-1].command == MAV.MAV_CMD_NAV_LAND
        assert len(bundle.fence) == report["mission_items"]["fence"] <= 64
        assert [(r.lat_deg, r.lon_deg) for r in bundle.rally] == [
            (round(bundle.home[0], 7), round(bundle.home[1], 7))]
        assert len(read_waypoints(farm_folder / f"{stem}.waypoints", "px4")) == entry["items"]
        track = read_sortie_geojson(farm_folder / f"{stem}.geojson")
        assert track.sortie == entry["sortie"]
        assert track.length_m == pytest.approx(entry["length_m"], abs=0.01)
        properties = json.loads((farm_folder / f"{stem}.geojson").read_text())["features"][0][
            "properties"]  # the sortie's coverage of R, as report.json gives it
        assert (properties["coverage_added"], properties["coverage_after"]) == (
            entry["coverage_added"], entry["coverage_after"])
        assert entry["flight_time_s"] <= 12 * 60
    assert report["mission_items"]["total"] == sum(s["items"] for s in sorties)
    assert report["patrol"]["coverage_after"] == [s["coverage_after"] for s in sorties]
    assert report["fence_fit"]["vertices_before"] == report["fence_fit"]["vertices_after"] == 32
    assert report["seed"] == 21 and report["waypoints"] > 0


def test_only_the_asked_formats_are_written_and_rtl_is_honoured(tmp_path):
    out = tmp_path / "rtl"
    assert main(["plan", FARM, "--out", str(out), "--seed", "3", "--format", "plan",
                 "--end", "rtl", "--firmware", "ardupilot", "--max-items", "60",
                 "--until-coverage", "0.6"]) == 0
    names = {p.name for p in out.iterdir()}
    assert not any(n.endswith((".waypoints", ".png")) or n.startswith("sortie-") and
                   n.endswith(".geojson") for n in names)
    report = json.loads((out / "report.json").read_text())
    for entry in report["sorties"]:
        bundle = read_plan(out / f"{entry['file']}.plan")
        assert bundle.firmware == "ardupilot" and len(bundle.mission) <= 60
        end = bundle.mission[-1].command
        assert end == (MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH if entry["end_used"] == "rtl"
                       else MAV.MAV_CMD_NAV_LAND)
    assert report["mission"]["formats"] == ["plan"]


def test_an_unsafe_sortie_writes_nothing(tmp_path, monkeypatch, capsys):
    def unsafe(*args, **kwargs):
        raise SafetyViolation("safety gate: leg 3 of sortie 1 enters no-fly zone 0")

    monkeypatch.setattr(Plan, "check", unsafe)  # the gate every sortie goes through
    out = tmp_path / "unsafe"
    assert main(["plan", FARM, "--out", str(out), "--seed", "3", "--until-coverage", "0.3"]) == 3
    assert not out.exists() and list(tmp_path.iterdir()) == []
    assert capsys.readouterr().err.strip().count("\n") == 0


def test_bad_mission_options_are_one_line_errors(tmp_path, capsys):
    assert main(["plan", FARM, "--out", str(tmp_path / "a"), "--max-fence-items", "4"]) == 2
    assert "--max-fence-items 4" in capsys.readouterr().err
    assert main(["plan", FARM, "--out", str(tmp_path / "b"), "--speed-m-s", "0"]) == 2
    assert "speed 0.0 m/s" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["plan", FARM, "--out", str(tmp_path / "c"), "--format", "plan,kml"])
    assert "unknown format kml" in capsys.readouterr().err


def test_many_no_fly_zones_are_merged_to_fit_and_home_stays_free():
    field = load_field(MISSIONS / "large.geojson")
    fitted, fit = fit_field_for_vehicle(field, 64)
    assert fence_item_count(fitted) == fit.vertices_after <= 64 < fit.vertices_before
    assert fit.nofly_zones_after < fit.nofly_zones_before
    home = shapely.Point(field.home)
    assert fitted.geofence.contains(home)
    assert not any(zone.intersects(home) for zone in fitted.nofly)
    free_before = field.geofence.difference(shapely.union_all(field.nofly))
    free_after = fitted.geofence.difference(shapely.union_all(fitted.nofly))
    assert free_before.buffer(1e-9).covers(free_after)
    assert 0 < fit.free_area_lost_m2 < 0.2 * 2.5e6
    same, unchanged = fit_field_for_vehicle(load_field(FARM), 64)
    assert same == load_field(FARM) and unchanged.free_area_lost_m2 == 0


@pytest.mark.parametrize("limit", [24, 40, 64])
def test_stopping_the_merges_early_keeps_the_best_fit(monkeypatch, limit):
    """The fit stops merging zones once merging alone loses more free area than the best
    fit so far: the fit kept must be the one trying every number of zones keeps."""
    import chaosmission.mission.exports as exports

    field = load_field(MISSIONS / "large.geojson")
    early = fit_field_for_vehicle(field, limit)
    monkeypatch.setattr(exports, "MERGE_LOSS_TOLERANCE_M2", float("inf"))
    every = fit_field_for_vehicle(field, limit)
    assert early == every


def test_mission_positions_follow_the_sortie_track(farm_folder):
    bundle = read_plan(farm_folder / "sortie-01.plan")
    track = read_sortie_geojson(farm_folder / "sortie-01.geojson")
    assert mission_positions(bundle.mission)[-1] == pytest.approx(track.positions[-1])
