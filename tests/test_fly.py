"""``chaosmission fly --sim``: a whole demo flight on the mock at a high time factor."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from chaosmission import metrics
from chaosmission.cli import main
from tests.conftest import MISSIONS

pytest.importorskip("sitl_mock")
FIELD = MISSIONS / "paper_case.geojson"
TIME_FACTOR = "50"


def test_demo_flight_stays_in_the_fence_and_covers_about_what_was_planned(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    if not hasattr(metrics, "flown_coverage"):
        pytest.skip("chaosmission.metrics.flown_coverage is not there yet")
    argv = ["fly", "--sim", str(FIELD), "--seed", "3", "--time-factor", TIME_FACTOR,
            "--out", str(tmp_path / "plan"), "--quiet"]  # fmt: skip
    assert main(argv) == 0  # a reported position outside the fence would exit 3
    line = capsys.readouterr().out.strip().splitlines()[-1]
    match = re.search(r"coverage flown ([\d.]+)% .* vs planned ([\d.]+)%", line)
    assert match, line
    flown, planned = (float(value) / 100 for value in match.groups())
    assert flown >= planned - 0.05, line


def test_demo_flies_a_plan_folder_and_reports_what_it_flew(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = tmp_path / "plan"
    assert main(["plan", str(FIELD), "--seed", "4", "--out", str(folder)]) == 0
    argv = ["fly", "--sim", str(folder), "--time-factor", TIME_FACTOR, "--quiet"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "read back identical" in out
    assert re.search(r"flew \d+ reported positions", out)


def test_fly_refuses_to_run_without_the_simulator(tmp_path: Path) -> None:
    with pytest.raises(SystemExit) as caught:
        main(["fly", str(tmp_path)])
    assert caught.value.code == 2
