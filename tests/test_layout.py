"""The package's layout rules: each stage imports only from the stages before it, and no
command module imports another (what two commands share lives outside the command modules)."""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "chaosmission"
STAGES = ("core", "field", "planning", "mission", "vehicle", "cli")
COMMANDS = ("plan", "show", "upload", "fly", "sim")


def imported_modules(path: Path) -> list[tuple[int, str]]:
    """(line, module) of every import in a file, the lazy ones inside functions included."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.append((node.lineno, node.module))
        elif isinstance(node, ast.Import):
            found.extend((node.lineno, alias.name) for alias in node.names)
    return found


def stage_modules() -> list[Path]:
    return sorted(p for stage in STAGES for p in (PACKAGE / stage).glob("*.py"))


def test_every_module_lives_in_a_stage():
    loose = sorted(p.name for p in PACKAGE.glob("*.py"))
    assert loose == ["__init__.py", "__main__.py"]
    assert {p.name for p in PACKAGE.iterdir() if p.is_dir() and p.name != "__pycache__"} == set(
        STAGES
    )


@pytest.mark.parametrize("path", stage_modules(), ids=lambda p: f"{p.parent.name}/{p.name}")
def test_no_stage_imports_a_later_one(path: Path):
    own = STAGES.index(path.parent.name)
    for line, module in imported_modules(path):
        parts = module.split(".")
        if parts[0] == "sitl_mock":
            assert path.parent.name == "cli", f"{path.name}:{line} imports the mock vehicle"
        if parts[0] != "chaosmission" or len(parts) < 2:
            continue
        assert parts[1] in STAGES, f"{path.name}:{line} imports {module}, outside every stage"
        assert STAGES.index(parts[1]) <= own, f"{path.name}:{line} imports {module}"


@pytest.mark.parametrize("command", COMMANDS)
def test_no_command_module_imports_another(command: str):
    others = {f"chaosmission.cli.{name}" for name in COMMANDS if name != command}
    for line, module in imported_modules(PACKAGE / "cli" / f"{command}.py"):
        assert module not in others, f"cli/{command}.py:{line} imports {module}"

