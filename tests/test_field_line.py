"""``plan`` and ``show`` say where the field lies and how large it is."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from chaosmission.cli.main import main
from tests.conftest import MISSIONS

FARM_LINE = "field centre 47.39347 N, 8.54803 E; geofence 405 m east-west by 310 m north-south"


def test_plan_and_show_print_the_field_centre_and_size(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "farm"
    argv = ["plan", str(MISSIONS / "farm.geojson"), "--seed", "5", "--no-predictability",
            "--until-coverage", "0.3", "--out", str(out)]
    assert main(argv) == 0
    assert FARM_LINE in capsys.readouterr().out.splitlines()
    assert main(["show", str(out)]) == 0
    assert f"  {FARM_LINE}" in capsys.readouterr().out.splitlines()
    assert main(["show", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["field"] == FARM_LINE
