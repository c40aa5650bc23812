"""``chaosmission plan``: the output contract, exit codes, and nothing half-written."""

from __future__ import annotations

import json
import os

import pytest

from chaosmission.cli.main import main
from tests.conftest import MISSIONS

REPORT_KEYS = {"seed", "k", "n1", "loops", "subregions", "safety_zones", "waypoints", "nt",
               "max_transition_steps", "path_length_m", "free_area_m2", "swath_m",
               "coverage_fraction", "lawnmower_ratio", "evenness_cv", "violations", "timings_s",
               "entries", "predictability"}


def test_plan_writes_path_geojson_and_report(tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["plan", str(MISSIONS / "paper_case.geojson"), "--out", str(out), "--seed", "7",
                 "--fence-margin-m", "0", "--nofly-margin-m", "0", "--method", "paper",
                 "--tracking-allowance-m", "0"])
    assert code == 0
    report = json.loads((out / "report.json").read_text())
    assert report.keys() >= REPORT_KEYS
    assert report["seed"] == 7 and report["violations"] == 0
    assert len(report["subregions"]) == 4 and report["max_transition_steps"] <= 2
    sizes = sorted(tuple(round(v, 6) for v in s["size_m"]) for s in report["subregions"])
    assert sizes == [(30, 40), (30, 40), (100, 30), (100, 30)]
    assert {"load", "rasterize", "decompose", "cover", "safety_gate", "metrics"} <= set(
        report["timings_s"])
    path = json.loads((out / "path.geojson").read_text())
    kinds = [f["properties"]["kind"] for f in path["features"]]
    assert kinds.count("path") == 1 and kinds.count("subregion") == 4
    assert kinds.count("safety_zone") == 4
    line = path["features"][0]["geometry"]["coordinates"]
    assert len(line) == report["waypoints"]
    assert all(8.55 < lon < 8.56 and 47.40 < lat < 47.41 for lon, lat in line)
    assert "wrote" in capsys.readouterr().out


def test_same_seed_gives_the_same_path(tmp_path):
    args = [str(MISSIONS / "farm.geojson"), "--seed", "42", "--until-coverage", "0.5"]
    assert main(["plan", *args, "--out", str(tmp_path / "a")]) == 0
    assert main(["plan", *args, "--out", str(tmp_path / "b")]) == 0
    a = json.loads((tmp_path / "a" / "path.geojson").read_text())["features"][0]
    b = json.loads((tmp_path / "b" / "path.geojson").read_text())["features"][0]
    assert a == b


def test_without_seed_a_secure_seed_is_drawn_and_recorded(tmp_path):
    assert main(["plan", str(MISSIONS / "farm.geojson"), "--until-coverage", "0.3",
                 "--out", str(tmp_path / "o")]) == 0
    seed = json.loads((tmp_path / "o" / "report.json").read_text())["seed"]
    assert isinstance(seed, int) and seed.bit_length() > 64


def test_bad_input_exits_2_with_one_line_and_writes_nothing(tmp_path, capsys):
    bad = tmp_path / "bad.geojson"
    bad.write_text("{not json")
    out = tmp_path / "out"
    assert main(["plan", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("chaosmission: ") and err.count("\n") == 1 and "bad.geojson" in err
    assert not out.exists()
    assert list(tmp_path.iterdir()) == [bad]


def test_refuses_to_overwrite_a_folder_that_is_not_a_plan(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    assert main(["plan", str(MISSIONS / "paper_case.geojson"), "--out", str(out)]) == 2
    assert "not a chaosmission output" in capsys.readouterr().err
    assert (out / "notes.txt").read_text() == "keep me"


def test_every_option_is_documented_in_help(capsys):
    with pytest.raises(SystemExit):
        main(["plan", "--help"])
    text = capsys.readouterr().out
    for option in ("--seed", "--k", "--n1", "--loops", "--order", "--resolution-m",
                   "--fence-margin-m", "--nofly-margin-m", "--swath-m", "--grid-angle",
                   "--candidates", "--accept-share"):
        assert option in text


@pytest.mark.parametrize("option", [["--fence-margin-m", "nan"], ["--swath-m", "inf"],
                                    ["--grid-angle", "nan"], ["--seed", "-1"],
                                    ["--resolution-m", "1e-9"], ["--nofly-margin-m", "-1"],
                                    ["--accept-share", "0"], ["--accept-share", "nan"],
                                    ["--accept-share", "1.5"]])
def test_numbers_that_cannot_be_planned_with_are_one_line_errors(tmp_path, capsys, option):
    assert main(["plan", str(MISSIONS / "paper_case.geojson"), "--out", str(tmp_path / "o"),
                 *option]) == 2
    err = capsys.readouterr().err
    assert err.startswith("chaosmission: ") and err.count("\n") == 1
    assert not (tmp_path / "o").exists()


def test_a_folder_with_a_stray_report_json_is_not_replaced(tmp_path, capsys):
    out = tmp_path / "docs"
    (out / "sub").mkdir(parents=True)
    (out / "report.json").write_text("{}")
    (out / "thesis.txt").write_text("keep")
    assert main(["plan", str(MISSIONS / "paper_case.geojson"), "--out", str(out)]) == 2
    assert "thesis.txt" in capsys.readouterr().err or (out / "thesis.txt").exists()
    assert (out / "thesis.txt").read_text() == "keep" and (out / "sub").is_dir()


def test_an_out_path_that_is_a_file_is_refused_before_planning(tmp_path, capsys):
    target = tmp_path / "afile"
    target.write_text("x")
    assert main(["plan", str(MISSIONS / "paper_case.geojson"), "--out", str(target)]) == 2
    assert "not a folder" in capsys.readouterr().err and target.read_text() == "x"


def test_a_killed_command_s_staging_folder_is_removed_by_the_next(tmp_path):
    """A command killed outright cannot remove its staging folder, which holds the patrol's
    files: the next plan into the same folder removes it, but not one whose command runs."""
    dead, alive = tmp_path / ".out.999999999.dead1234", tmp_path / f".out.{os.getpid()}.live5678"
    for staging in (dead, alive):
        staging.mkdir()
        (staging / "sortie-01.plan").write_text("{}")
    assert main(["plan", str(MISSIONS / "paper_case.geojson"), "--seed", "1",
                 "--out", str(tmp_path / "out")]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == [alive.name, "out"]
