"""``chaosmission upload`` through ``cli.main``: exit codes, one-line messages, kept plans."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from chaosmission.cli.main import main
from chaosmission.core import errors
from tests.conftest import MISSIONS

pytest.importorskip("sitl_mock")
FIELD = MISSIONS / "paper_case.geojson"


def one_error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err, err
    assert err.startswith("chaosmission: ")
    return err


@pytest.fixture(scope="module")
def planned(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A plan folder written by ``upload --sim`` itself (planned from the field)."""
    out = tmp_path_factory.mktemp("upload") / "plan"
    assert main(["upload", "--sim", str(FIELD), "--seed", "5", "--out", str(out), "--quiet"]) == 0
    return out


def test_field_is_planned_kept_and_verified_on_the_simulator(
    planned: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert (planned / "sortie-01.plan").is_file()
    assert json.loads((planned / "report.json").read_text())["seed"] == 5


def test_plan_file_and_folder_upload_to_the_simulator(
    planned: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for target in (planned / "sortie-01.plan", planned):
        assert main(["upload", "--sim", str(target)]) == 0
        out = capsys.readouterr().out
        assert "read back identical" in out.splitlines()[-1]
        assert "sortie-01.plan (sortie 1 of 1)" in out


def test_default_output_folder_is_new_timestamped_and_printed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["upload", "--sim", str(FIELD), "--seed", "2"]) == 0
    (folder,) = (tmp_path / "chaosmission-out").iterdir()
    out = capsys.readouterr().out
    assert f"into chaosmission-out/{folder.name}" in out
    assert "seed 2" not in out and "its report.json holds the seed" in out
    assert (folder / "sortie-01.plan").is_file()


def test_tampered_plan_fails_the_safety_gate_before_any_link(
    planned: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    plan = json.loads((planned / "sortie-01.plan").read_text())
    waypoint = next(i for i in plan["mission"]["items"] if i.get("command") == 16)
    waypoint["params"][4] += 0.05  # latitude far outside the fence
    tampered = tmp_path / "tampered.plan"
    tampered.write_text(json.dumps(plan))
    code = main(["upload", "--connection", "udpin://127.0.0.1:9", str(tampered)])
    assert code == errors.SafetyViolation.exit_code
    assert "tampered.plan" in one_error_line(capsys)


@pytest.mark.parametrize(
    ("argv", "error", "text"),
    [
        (["does-not-exist.plan"], errors.FieldError, "no such file or folder"),
        (["--sortie", "4", "{planned}"], errors.FieldError, "there is no sortie 4"),
        (["--connection", "bogus://nowhere", "{planned}"], errors.ConnectionFailed,
         "cannot open connection bogus://nowhere"),
        (["--connection", "udpin://127.0.0.1:{port}", "--connect-timeout-s", "0.3", "{planned}"],
         errors.NoVehicle, "no autopilot heard"),
    ],
)  # fmt: skip
def test_errors_are_one_line_with_their_own_exit_code(
    argv: list[str],
    error: type[errors.ChaosmissionError],
    text: str,
    planned: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    from sitl_mock import free_udp_port

    filled = [a.format(planned=planned, port=free_udp_port()) for a in argv]
    assert main(["upload", *filled]) == error.exit_code
    assert text in one_error_line(capsys)
