"""A wind forecast: how it reaches the sorties' times, the report and the vehicle commands."""

from __future__ import annotations

import json
import re

import pytest

from chaosmission.cli.main import main
from chaosmission.planning.flight_model import Wind
from chaosmission.vehicle.sortie import load_sortie
from tests.conftest import MISSIONS

FIELD = str(MISSIONS / "farm.geojson")
PARTIAL = ["--seed", "5", "--until-coverage", "0.3", "--no-predictability"]


@pytest.fixture(scope="module")
def ardupilot_folders(tmp_path_factory) -> tuple:
    """The same partial ArduPilot plan of the farm (the same tracking allowance), in calm
    air and in a west wind."""
    root = tmp_path_factory.mktemp("wind")
    calm, windy = root / "calm", root / "windy"
    common = ["plan", FIELD, *PARTIAL, "--firmware", "ardupilot", "--quiet",
              "--tracking-allowance-m", "2"]
    assert main([*common, "--out", str(calm)]) == 0
    assert main([*common, "--wind", "8@270", "--out", str(windy)]) == 0
    return calm, windy


def _report(folder) -> dict:
    return json.loads((folder / "report.json").read_text())


def test_the_sorties_are_timed_and_sized_in_the_wind(ardupilot_folders) -> None:
    """The path is the same (the wind changes the timing, not the chaotic choice); the
    sorties take longer in wind, so more of them fly it, each within the endurance."""
    calm, windy = (_report(f) for f in ardupilot_folders)
    assert calm["waypoints"] == windy["waypoints"]
    assert calm["mission"]["wind"] is None
    assert calm["mission"]["flight_times_assume"].startswith("calm air")
    wind = windy["mission"]["wind"]
    assert wind["speed_m_s"] == 8.0 and wind["from_deg"] == 270.0 and wind["modelled"]
    assert wind["height_m"] == 60.0
    assert wind["speed_at_altitude_m_s"] == pytest.approx(Wind(8, 270).speed_at(40.0), abs=1e-3)
    assert windy["mission"]["flight_times_assume"].startswith("a wind of 8 m/s from 270")
    assert windy["patrol"]["flight_time_s"] > 1.1 * calm["patrol"]["flight_time_s"]
    assert len(windy["sorties"]) >= len(calm["sorties"])
    assert all(s["flight_time_s"] <= 20 * 60 for s in windy["sorties"])


def test_the_tracking_allowance_grows_with_the_wind_at_the_flight_altitude(tmp_path) -> None:
    """2 m on ArduPilot in calm air, 0.1 m more per m/s of wind at 40 m (6.5 m/s there for
    8 m/s at 60 m), and the plan keeps it from the fence."""
    assert main(["plan", FIELD, *PARTIAL, "--firmware", "ardupilot", "--wind", "8@270",
                 "--quiet", "--out", str(tmp_path / "w")]) == 0
    report = _report(tmp_path / "w")
    assert report["tracking_allowance_m"] == pytest.approx(2.7)
    assert report["gate"]["min_fence_clearance_m"] >= report["fence_margin_m"] + 2.7 - 1e-6


def test_a_vehicle_command_times_the_sortie_in_its_plans_wind_unless_given_another(
        ardupilot_folders) -> None:
    calm, windy = ardupilot_folders
    quiet = lambda _text: None  # noqa: E731
    planned = load_sortie(windy, 1, quiet)
    assert planned.wind == Wind(8.0, 270.0)
    stronger = load_sortie(windy, 1, quiet, wind=Wind(12.0, 270.0))
    in_calm = load_sortie(calm, 1, quiet)
    assert in_calm.wind is None
    assert (stronger.flight_time().total_s > planned.flight_time().total_s
            > in_calm.flight_time().total_s)


def test_px4_says_its_times_stay_calm_air(tmp_path, capsys) -> None:
    assert main(["plan", FIELD, *PARTIAL, "--wind", "8@270", "--out", str(tmp_path / "p")]) == 0
    out = capsys.readouterr().out
    assert "flight times assume calm air: the wind model is fitted on ArduPilot SITL only" in out
    assert _report(tmp_path / "p")["mission"]["wind"]["modelled"] is False


@pytest.mark.parametrize("given", ["8", "8@", "fast@270", "-3@90", "nan@10"])
def test_a_malformed_wind_is_refused_in_one_line(given, tmp_path, capsys) -> None:
    with pytest.raises(SystemExit) as stop:
        main(["plan", FIELD, "--wind", given, "--out", str(tmp_path / "x")])
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert "--wind" in err[-1] and "Traceback" not in "".join(err)
    assert not (tmp_path / "x").exists()


def test_the_mock_vehicle_in_the_same_wind_flies_the_windy_estimate(tmp_path, capsys) -> None:
    """An ArduPilot sortie planned for 8 m/s at 60 m, flown by the mock in the 6.5 m/s that
    blows at 40 m: flown / estimate near 1, as ArduCopter SITL flies it."""
    argv = ["fly", "--sim", str(MISSIONS / "paper_case.geojson"), "--seed", "3",
            "--firmware", "ardupilot", "--wind", "8@270", "--sim-wind", "6.53@270",
            "--time-factor", "50", "--no-predictability", "--set-params", "--out",
            str(tmp_path / "p"),
            "--quiet"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    match = re.search(r"flown/estimate ([\d.]+)\)", out)
    assert match, out
    assert 0.90 <= float(match.group(1)) <= 1.05, out


def test_a_wind_given_at_its_own_height_is_kept_with_it(tmp_path) -> None:
    """A reading at the flight altitude (6.5 m/s at 40 m) is that wind there, recorded with
    its height, and read back so by the vehicle commands."""
    folder = tmp_path / "at40"
    assert main(["plan", FIELD, *PARTIAL, "--firmware", "ardupilot", "--wind", "6.5@270@40",
                 "--quiet", "--out", str(folder)]) == 0
    mission = _report(folder)["mission"]
    assert mission["wind"]["height_m"] == 40.0
    assert mission["wind"]["speed_at_altitude_m_s"] == pytest.approx(6.5)
    assert "6.5 m/s from 270 degrees at 40 m, 6.5 m/s at the 40 m" in mission[
        "flight_times_assume"]
    assert load_sortie(folder, 1, lambda _text: None).wind == Wind(6.5, 270.0, 40.0)
