"""`chaosmission show`: a plan folder or a single .plan, as text or JSON."""

from __future__ import annotations

import json

import pytest

from chaosmission.cli.main import main
from tests.conftest import MISSIONS, SAMPLES


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("show") / "farm"
    assert main(["plan", str(MISSIONS / "farm.geojson"), "--out", str(out), "--seed", "9",
                 "--endurance-min", "10", "--until-coverage", "0.6"]) == 0
    return out


def test_a_folder_summary_lists_every_sortie(folder, capsys):
    assert main(["show", str(folder), "--show-seed"]) == 0
    text = capsys.readouterr().out
    report = json.loads((folder / "report.json").read_text())
    assert f"seed {report['seed']}" in text
    assert f"patrol: {len(report['sorties'])} sorties" in text
    rows = [line.split() for line in text.splitlines() if line.strip()[:1].isdigit()]
    assert [int(r[0]) for r in rows] == [s["sortie"] for s in report["sorties"]]
    assert [int(r[1]) for r in rows] == [s["items"] for s in report["sorties"]]
    assert rows[-1][-1] == f"{report['sorties'][-1]['coverage_after']:.1%}"


def test_json_is_the_same_figures(folder, capsys):
    assert main(["show", str(folder), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    report = json.loads((folder / "report.json").read_text())
    assert summary["sorties"] == report["sorties"]
    assert summary["patrol"]["items"] == report["mission_items"]["total"]


def test_a_single_plan_is_summarised_from_its_items(folder, capsys):
    assert main(["show", str(folder / "sortie-01.plan"), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    entry = json.loads((folder / "report.json").read_text())["sorties"][0]
    assert summary["items"] == entry["items"]
    assert summary["end"] == "land" and summary["rally"] == 1
    assert summary["length_m"] == pytest.approx(entry["length_m"], rel=1e-3)
    assert summary["flight_time_s"] == pytest.approx(entry["flight_time_s"], rel=1e-3)


def test_a_plan_written_by_qgroundcontrol_is_summarised(capsys):
    sample = SAMPLES / "qgc_PX4SITL-PX4-MultiRotor.plan"
    if not sample.exists():
        pytest.skip(f"sample {sample.name} not available in {SAMPLES}")
    assert main(["show", str(sample)]) == 0
    assert "plan file" in capsys.readouterr().out


def test_what_is_not_a_plan_is_a_one_line_error(tmp_path, capsys):
    assert main(["show", str(tmp_path / "missing")]) == 2
    assert main(["show", str(tmp_path)]) == 2
    (tmp_path / "notes.txt").write_text("hello")
    assert main(["show", str(tmp_path / "notes.txt")]) == 2
    errors = capsys.readouterr().err.strip().splitlines()
    assert len(errors) == 3 and all(e.startswith("chaosmission: ") for e in errors)
    assert "no report.json" in errors[1]


def test_a_sortie_adding_almost_nothing_is_named_in_the_summary(folder, tmp_path, capsys):
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(folder, copy)
    report = json.loads((copy / "report.json").read_text())
    report["sorties"][-1]["coverage_added"] = 0.001
    (copy / "report.json").write_text(json.dumps(report))
    assert main(["show", str(copy)]) == 0
    text = capsys.readouterr().out
    last = report["sorties"][-1]
    assert f"  sortie {last['sortie']} adds 0.1% in {last['flight_time_s'] / 60:.1f} min: " in text
