"""``chaosmission fly --sim``: a whole demo flight on the mock at a high time factor."""

from __future__ import annotations

import json
import re
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from chaosmission.cli.fly import coverage_basis, coverage_line
from chaosmission.cli.main import main
from chaosmission.mission.qgc_plan import read_plan
from chaosmission.mission.sortie_geojson import sortie_path
from chaosmission.vehicle.flight import FlightRecord
from chaosmission.vehicle.sortie import Sortie
from tests.conftest import MISSIONS

pytest.importorskip("sitl_mock")
FIELD = MISSIONS / "paper_case.geojson"
TIME_FACTOR = "50"


def _planned(tmp_path_factory: pytest.TempPathFactory, field: Path, *options: str) -> Path:
    """A plan folder of ``field``, planned once for the tests of this module that read it."""
    folder = tmp_path_factory.mktemp("fly") / "plan"
    assert main(["plan", str(field), *options, "--out", str(folder)]) == 0
    return folder


@pytest.fixture(scope="module")
def paper_folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The paper case's complete default pass (seed 4)."""
    return _planned(tmp_path_factory, FIELD, "--seed", "4")


@pytest.fixture(scope="module")
def farm_folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The farm in more than one sortie (seed 5, 60 % of a pass)."""
    return _planned(tmp_path_factory, MISSIONS / "farm.geojson", "--seed", "5",
                    "--until-coverage", "0.6")


def test_demo_flight_stays_in_the_fence_and_covers_about_what_was_planned(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["fly", "--sim", str(FIELD), "--seed", "3", "--time-factor", TIME_FACTOR,
            "--out", str(tmp_path / "plan"), "--quiet"]  # fmt: skip
    assert main(argv) == 0  # a reported position outside the fence would exit 3
    flight, line = capsys.readouterr().out.strip().splitlines()[-2:]
    match = re.search(r"coverage flown: saw ([\d.]+)% of what the camera can reach \(planned "
                      r"([\d.]+)%\); from \d+ reported positions at swath 10 m$", line)
    assert match, line
    flown, planned = (float(value) / 100 for value in match.groups())
    assert flown >= planned - 0.05, line
    # The mock flies on the firmware's clock (the model PX4 SITL confirms), measured from
    # its own arming to its own disarming; its track keeps margin + tracking allowance.
    times = re.search(r"flew ([\d.]+) min from arming to disarming \(estimate ([\d.]+) min, "
                      r"flown/estimate ([\d.]+)\); closest to the fence ([\d.]+) m \(margin "
                      r"5 m\); to a no-fly zone ([\d.]+) m \(margin 10 m\)", flight)
    assert times, flight
    assert 0.97 <= float(times.group(3)) <= 1.03, flight
    assert float(times.group(4)) >= 5.0 and float(times.group(5)) >= 10.0, flight


def test_demo_flies_a_plan_folder_and_reports_what_it_flew(
    paper_folder: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["fly", "--sim", str(paper_folder), "--time-factor", TIME_FACTOR, "--quiet"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "read back identical" in out
    match = re.search(r"coverage flown: saw ([\d.]+)% of what the camera can reach \(planned "
                      r"([\d.]+)%\); from \d+ reported positions", out)
    assert match, out
    flown, planned = (float(value) / 100 for value in match.groups())
    assert flown >= planned - 0.05, out


def test_fly_refuses_to_run_without_the_simulator(tmp_path: Path) -> None:
    with pytest.raises(SystemExit) as caught:
        main(["fly", str(tmp_path)])
    assert caught.value.code == 2


def _folder_sortie(folder: Path) -> Sortie:
    path = folder / "sortie-01.plan"
    return Sortie(path, 1, 1, read_plan(path))


def _planned_track(sortie: Sortie) -> FlightRecord:
    lat, lon = np.array(sortie_path(sortie.bundle)).T
    times = np.arange(len(lat), dtype=float)
    return FlightRecord(times, lat, lon, np.full(len(lat), 40.0), 0.0, times[-1])


def test_a_plan_folder_flown_alone_is_measured_on_cells_rebuilt_from_its_fence(
    farm_folder: Path
) -> None:
    sortie = _folder_sortie(farm_folder)
    report = json.loads((sortie.path.parent / "report.json").read_text())
    basis = coverage_basis(sortie)
    # the farm's cells the camera can reach come back exactly
    assert basis.grid.free_area_m2 == report["reach"]["reach_area_m2"]
    count = len(report["sorties"])
    assert count > 1
    line = coverage_line(replace(sortie, count=count), _planned_track(sortie))
    planned = report["sorties"][0]["coverage_added"]
    assert line.startswith(f"coverage flown by sortie 1 of {count}: saw "), line
    assert f"(planned {planned:.1%}); from " in line, line
    assert line.endswith(" at swath 10 m"), line
    flown = float(re.search(r"saw ([\d.]+)%", line).group(1)) / 100
    assert abs(flown - planned) < 0.02, line


def test_the_coverage_line_says_why_it_cannot_measure(tmp_path: Path, paper_folder: Path
                                                     ) -> None:
    # a copy: this test rewrites and removes its report.json
    sortie = _folder_sortie(Path(shutil.copytree(paper_folder, tmp_path / "plan")))
    track = _planned_track(sortie)
    report = sortie.path.parent / "report.json"
    good = json.loads(report.read_text())

    def reason_for(body: str) -> str:
        report.write_text(body)
        line = coverage_line(sortie, track)
        prefix = f"flew {len(track.lat)} reported positions; {report} does not describe the plan ("
        assert line.startswith(prefix) and line.endswith("), so the planned coverage is not known")
        return line[len(prefix):-len("), so the planned coverage is not known")]

    assert reason_for("{}") == "no 'coverage_fraction'"
    assert reason_for("null") == reason_for("[1]") == "it is not a JSON object"
    for key, value, reason in [
        ("free_area_m2", 0, "0 is not a positive finite number"),
        ("resolution_m", -1, "-1 is not a positive finite number"),
        ("grid_angle_deg", "nan", "'nan' is not a finite number"),
        ("frame", {"lon0": 8.5, "lat0": 95}, "frame centre (8.5, 95.0) is not a lon/lat position"),
    ]:
        assert reason_for(json.dumps({**good, key: value})) == reason, key
    many = {**good, "sorties": [{"file": "sortie-07", "coverage_added": 0.5}] * 2}
    assert reason_for(json.dumps(many)) == "none of its 2 sorties is sortie-01"
    assert reason_for(json.dumps({**good, "sorties": [1, 2]})) == (
        "its sortie 1 is not a JSON object")
    report.write_text(json.dumps(good))  # the paper case's grid-aligned edges come back smaller
    assert "cells rebuilt from the sortie's fence, which hold" in coverage_line(sortie, track)
    report.write_text("{not json")
    assert coverage_line(sortie, track) == (
        f"flew {len(track.lat)} reported positions; {report} cannot be read, so the planned "
        "coverage is not known")
    report.unlink()
    assert coverage_line(sortie, track).endswith(
        "the planned coverage is known only for a plan folder (with its report.json) or a "
        "field file")


def test_a_sortie_file_given_on_its_own_is_found_in_its_folders_report(farm_folder: Path
                                                                      ) -> None:
    path = farm_folder / "sortie-02.plan"
    sortie = Sortie(path, 1, 1, read_plan(path))  # as `fly DIR/sortie-02.plan` resolves it
    sorties = json.loads((farm_folder / "report.json").read_text())["sorties"]
    added, after = sorties[1]["coverage_added"], sorties[1]["coverage_after"]
    line = coverage_line(sortie, _planned_track(sortie))
    assert line.startswith(f"coverage flown by sortie 2 of {len(sorties)}: saw "), line
    match = re.search(r"added ([\d.]+)% \(planned ([\d.]+)%\), ([\d.]+)% seen after it with "
                      r"the sorties before it as planned \(planned ([\d.]+)%\)", line)
    assert match, line
    got_added, planned_added, got_after, planned_after = (float(v) for v in match.groups())
    assert (planned_added, planned_after) == (round(added * 100, 1), round(after * 100, 1))
    got_added, got_after = got_added / 100, got_after / 100
    # flying the planned track adds what the plan says, and leaves what it says after it
    assert abs(got_added - added) < 0.01 and abs(got_after - after) < 0.01, line
