"""What ``plan`` tells at a glance, --quiet, --version, the progress bar on a terminal, a
closed pipe, and the checks that refuse a field before the expensive stages."""

from __future__ import annotations

import fcntl
import json
import os
import pty
import struct
import subprocess
import sys
import termios
from pathlib import Path

import pytest
import shapely

from chaosmission import __version__
from chaosmission.cli.main import main
from chaosmission.field.projection import LocalFrame
from chaosmission.field.reader import Field
from chaosmission.mission.build import MissionSettings
from chaosmission.mission.reach import check_field_fits
from chaosmission.mission.sorties import SortieError, SortieLimits, flight_model
from chaosmission.planning.pipeline import PlanSettings
from tests.conftest import MISSIONS, REPO

FARM = str(MISSIONS / "farm.geojson")
#: A third of a pass: what these tests check does not need a complete one.
PARTIAL = ["--until-coverage", "0.3"]


def test_plan_ends_with_sorties_time_coverage_gap_and_folder(tmp_path, capsys):
    out = tmp_path / "farm"
    # half a pass: still more than one sortie, so the line's plural is checked
    assert main(["plan", FARM, "--out", str(out), "--seed", "5", "--until-coverage", "0.5"]) == 0
    last = capsys.readouterr().out.splitlines()[-1]
    report = json.loads((out / "report.json").read_text())
    patrol = report["patrol"]
    minutes = round(patrol["flight_time_s"] / 60)
    hours = f"{minutes // 60} h {minutes % 60:02d} min" if minutes >= 60 else f"{minutes} min"
    assert last == (f"{patrol['sorties']} sorties, {hours} in the air, coverage "
                    f"{patrol['coverage_after'][-1]:.1%}, largest unseen patch "
                    f"{report['surveillance']['largest_gap_m2']:.0f} m2, plan folder {out}")


def test_quiet_plan_prints_the_last_line_only(tmp_path, capsys):
    out = tmp_path / "o"
    seed = str(2 ** 100 + 5)  # not guessable: no warning
    assert main(["plan", FARM, "--out", str(out), "--seed", seed, "--n1", "60", *PARTIAL]) == 0
    full = capsys.readouterr().out.splitlines()
    assert main(["plan", FARM, "--out", str(out), "--seed", seed, "--n1", "60", *PARTIAL,
                 "--quiet"]) == 0
    captured = capsys.readouterr()
    assert captured.out.splitlines() == full[-1:] and captured.err == ""


def test_version(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0 and capsys.readouterr().out == f"chaosmission {__version__}\n"


def _command(*args: str) -> list[str]:
    return [sys.executable, "-m", "chaosmission", *args]


def test_a_closed_pipe_ends_show_quietly(tmp_path):
    out = tmp_path / "o"
    assert main(["plan", FARM, "--out", str(out), "--seed", "5", "--n1", "40", *PARTIAL,
                 "--no-predictability", "--format", "plan"]) == 0
    child = subprocess.Popen(_command("show", str(out), "--json"), cwd=REPO,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    child.stdout.close()  # the reader is gone before the first line is written
    assert child.wait(timeout=60) == 141
    assert child.stderr.read() == b""


def _on_a_terminal(args: list[str]) -> tuple[int, str]:
    """Run the command with stderr on a 100 x 30 pseudo-terminal; exit code and stderr."""
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 30, 100, 0, 0))
    child = subprocess.Popen(args, cwd=REPO, stdout=subprocess.DEVNULL, stderr=slave)
    os.close(slave)
    chunks = []
    while True:
        try:
            chunk = os.read(master, 4096)
        except OSError:  # the child closed the terminal
            break
        if not chunk:
            break
        chunks.append(chunk)
    os.close(master)
    return child.wait(timeout=120), b"".join(chunks).decode("utf-8", "replace")


def test_progress_bar_names_the_stages_on_a_terminal_only(tmp_path):
    """On a terminal only: with stderr captured (a pipe), the other tests see none."""
    args = ["plan", str(MISSIONS / "paper_case.geojson"), "--out", str(tmp_path / "o"),
            "--seed", "5", "--n1", "40", *PARTIAL, "--format", "plan"]
    code, err = _on_a_terminal(_command(*args))
    assert code == 0
    for stage in ("rasterizing", "decomposing", "planning the path", "splitting into sorties",
                  "scoring unpredictability", "writing report.json"):
        assert f"planning: {stage}" in err
    code, err = _on_a_terminal(_command(*args, "--quiet"))
    assert code == 0 and "planning:" not in err


def _rectangle_field(tmp_path: Path, width_m: float, height_m: float, home: bool) -> Path:
    frame = LocalFrame(8.3, 47.2)
    fence = frame.geometry_to_geo(shapely.box(0, 0, width_m, height_m))
    features = [{"type": "Feature", "properties": {"role": "geofence"},
                 "geometry": shapely.geometry.mapping(fence)}]
    if home:
        lon, lat = frame.to_geo(10.0, 10.0)
        features.append({"type": "Feature", "properties": {"role": "home"},
                         "geometry": {"type": "Point", "coordinates": [float(lon), float(lat)]}})
    path = tmp_path / "field.geojson"
    path.write_text(json.dumps({"type": "FeatureCollection", "features": features}))
    return path


def test_a_field_beyond_the_battery_is_refused_before_planning(tmp_path, capsys):
    field = _rectangle_field(tmp_path, 30_000, 20_000, home=True)
    out = tmp_path / "o"
    assert main(["plan", str(field), "--out", str(out), "--resolution-m", "4"]) == 2
    err = capsys.readouterr().err
    head = "chaosmission: the free area reaches "
    assert err.startswith(head) and err.count("\n") == 1 and err.endswith(
        "--endurance-min is 20\n")
    reach_km = float(err[len(head):].split(" km from home")[0])
    assert abs(reach_km - (29_985 ** 2 + 19_985 ** 2) ** 0.5 / 1000) < 0.05  # corner to corner
    assert sorted(p.name for p in tmp_path.iterdir()) == ["field.geojson"]


def test_a_grid_too_large_is_refused_before_planning(tmp_path, capsys):
    field = _rectangle_field(tmp_path, 30_000, 20_000, home=True)
    assert main(["plan", str(field), "--out", str(tmp_path / "o"), "--resolution-m", "0.5",
                 "--endurance-min", "1000"]) == 2
    err = capsys.readouterr().err
    assert "0.5 m grid over this field has at least 2,39" in err and "at most 80,000,000" in err


def test_the_reach_bound_is_the_straight_round_trip_to_the_farthest_free_point():
    """Home 10 m inside a corner of a 1000 x 500 m field, 5 m fence margin: the farthest
    free point is the opposite corner inside the margin, (995, 495)."""
    frame = LocalFrame(8.3, 47.2)
    home = tuple(float(v) for v in frame.to_geo(10.0, 10.0))
    field = Field("f", frame.geometry_to_geo(shapely.box(0, 0, 1000, 500)), (), home)
    plan, mission = PlanSettings(fence_margin_m=5.0), MissionSettings()
    model = flight_model(mission)
    reach = ((995 - 10) ** 2 + (495 - 10) ** 2) ** 0.5
    seconds = (model.takeoff_s(40.0) + model.landing_s(40.0)
               + 2 * (reach - plan.swath_m / 2) / model.cruise_m_s)
    check_field_fits(field, plan, mission, SortieLimits(endurance_min=seconds / 60 + 0.01))
    with pytest.raises(SortieError, match=f"reaches {reach / 1000:.2f} km from home"):
        check_field_fits(field, plan, mission, SortieLimits(endurance_min=seconds / 60 - 0.01))


RULE = "120 m in the EU open category, 400 ft in the US under Part 107"


@pytest.mark.parametrize(("options", "message"), [
    (["--altitude-m", "150"],
     f"--altitude-m 150 is above the 120 m ceiling over the take-off point ({RULE}); give "
     "--max-altitude-m only where you are allowed to fly higher"),
    (["--altitude-m", "150", "--max-altitude-m", "140"],
     "--altitude-m 150 is above the 140 m ceiling (--max-altitude-m) over the take-off point"),
    (["--altitude-m", "20", "--max-altitude-m", "25", "--end", "rtl"],
     "--end rtl: an RTL climbs to 30 m (px4's default RTL_RETURN_ALT), above the 25 m ceiling "
     "(--max-altitude-m) over the take-off point; or end with land or loiter"),
    (["--max-altitude-m", "nan"], "--max-altitude-m must be a positive number of metres"),
])
def test_altitudes_above_the_ceiling_are_refused(tmp_path, capsys, options, message):
    out = tmp_path / "o"
    assert main(["plan", FARM, "--out", str(out), *options]) == 2
    assert capsys.readouterr().err == f"chaosmission: {message}\n"
    assert not out.exists()


def test_a_raised_ceiling_plans_and_the_output_says_altitudes_are_above_take_off(
        tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["plan", FARM, "--out", str(out), "--seed", "5", "--n1", "60", *PARTIAL,
                 "--no-predictability", "--altitude-m", "130", "--max-altitude-m", "140"]) == 0
    assert ("altitudes are above the take-off point (home), not above the ground under the "
            "path: flight 130 m, ceiling 140 m") in capsys.readouterr().out.splitlines()
    assert json.loads((out / "report.json").read_text())["mission"]["altitude_m"] == 130
    # 120 m is the default ceiling's edge: allowed
    assert main(["plan", FARM, "--out", str(out), "--seed", "5", "--n1", "60", *PARTIAL,
                 "--no-predictability", "--altitude-m", "120"]) == 0
