"""The patrol kept private: the plan folder is its owner's only, the seed stays off the
terminal unless asked for, the preview names the field by its file name without the seed,
and a guessable --seed is called so."""

from __future__ import annotations

import json
import os
import stat

import pytest

from chaosmission.cli.main import main
from chaosmission.mission.preview import preview_title
from chaosmission.mission.sorties import plan_sorties
from chaosmission.planning.pipeline import PlanSettings, plan_field
from tests.conftest import MISSIONS

FARM = str(MISSIONS / "farm.geojson")
#: A third of a pass: privacy does not need a complete one.
QUICK = ["--n1", "40", "--no-predictability", "--until-coverage", "0.3"]


@pytest.fixture
def open_umask():
    previous = os.umask(0o022)  # the usual umask, which lets every user read new files
    yield
    os.umask(previous)


def test_the_plan_folder_is_its_owner_s_only(tmp_path, open_umask):
    out = tmp_path / "o"
    assert main(["plan", FARM, "--out", str(out), *QUICK, "--quiet"]) == 0
    assert stat.S_IMODE(out.stat().st_mode) == 0o700
    modes = {p.name: stat.S_IMODE(p.stat().st_mode) for p in out.iterdir()}
    assert {"report.json", "path.geojson", "preview.png", "sortie-01.plan"} <= set(modes)
    assert set(modes.values()) == {0o600}
    # replaced in place: still private
    assert main(["plan", FARM, "--out", str(out), *QUICK, "--quiet"]) == 0
    assert stat.S_IMODE(out.stat().st_mode) == 0o700


def test_the_seed_is_printed_only_when_asked(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["plan", FARM, "--out", str(out), *QUICK]) == 0
    printed = capsys.readouterr()
    seed = json.loads((out / "report.json").read_text())["seed"]
    assert str(seed)[:6] not in printed.out + printed.err
    assert main(["show", str(out)]) == 0
    shown = capsys.readouterr().out
    assert str(seed)[:6] not in shown and "seed hidden (--show-seed)" in shown
    assert main(["show", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["seed"] is None
    assert main(["show", str(out), "--show-seed"]) == 0
    assert f"seed {seed}" in capsys.readouterr().out
    assert main(["plan", FARM, "--out", str(out), *QUICK, "--show-seed"]) == 0
    seed = json.loads((out / "report.json").read_text())["seed"]
    assert f", seed {seed}" in capsys.readouterr().out.splitlines()[0]


def test_a_patrol_replays_from_its_report_s_seed(tmp_path):
    first, again = tmp_path / "first", tmp_path / "again"
    assert main(["plan", FARM, "--out", str(first), *QUICK, "--quiet"]) == 0
    seed = json.loads((first / "report.json").read_text())["seed"]
    assert main(["plan", FARM, "--out", str(again), *QUICK, "--quiet", "--seed", str(seed)]) == 0
    assert (first / "sortie-01.plan").read_bytes() == (again / "sortie-01.plan").read_bytes()
    path = [json.loads((d / "path.geojson").read_text())["features"][0] for d in (first, again)]
    assert path[0] == path[1]


def test_the_preview_names_the_field_by_file_name_without_the_seed():
    seed = 123456789012345678901234567890
    plan = plan_field(FARM, PlanSettings(seed=seed, n1=40, score_predictability=False))
    title = preview_title(plan, plan_sorties(plan))  # the figure's own (test_preview)
    assert title.startswith("farm.geojson: ") and str(MISSIONS) not in title
    assert "seed" not in title and "123456" not in title


@pytest.mark.parametrize(("seed", "bits"), [("5", 3), (str(2 ** 63), 64), (str(2 ** 63 - 1), 63)])
def test_a_seed_under_64_bits_is_called_guessable(tmp_path, capsys, seed, bits):
    assert main(["plan", FARM, "--out", str(tmp_path / "o"), *QUICK, "--quiet",
                 "--seed", seed]) == 0
    out = capsys.readouterr().out.splitlines()
    warning = (f"warning: the --seed given has {bits} bits, fewer than 64: it is guessable, and "
               "whoever guesses it can compute the whole patrol; leave --seed out for 128 "
               "secure random bits")
    assert out[:-1] == ([warning] if bits < 64 else [])
