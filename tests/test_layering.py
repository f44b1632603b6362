r"""The three layers' arrows point down only (``README.md``, "Layout")."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def imported_modules(package: str) -> dict[str, set[str]]:
    r"""``file -> every module it imports`` (at any depth: lazy imports count too)."""
    out = {}
    for path in sorted((ROOT / package).rglob("*.py")):
        names = set()
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(node, ast.Import):
                names.update(alias.name for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names.add(node.module)
        out[str(path.relative_to(ROOT))] = names
    return out


def offenders(package: str, forbidden: tuple[str, ...]) -> list[str]:
    return [
        f"{file} imports {name}"
        for file, names in imported_modules(package).items()
        for name in sorted(names)
        if name.split(".")[0] in forbidden or any(name == f or name.startswith(f + ".") for f in forbidden)
    ]


@pytest.mark.parametrize(
    "package, forbidden",
    [
        ("botorch_pkpbo", ("planner", "pkpbo")),  # the plugin knows nothing of driving
        ("planner", ("pkpbo", "botorch_pkpbo")),
        ("planner/ocp", ("torch", "gpytorch", "botorch", "planner.drivers")),  # the CasADi side
    ],
)
def test_arrows_point_down(package, forbidden):
    assert offenders(package, forbidden) == []


def test_the_loop_imports_nothing_from_the_sessions():
    loop = imported_modules("botorch_pkpbo")["botorch_pkpbo/loop.py"]
    assert not {name for name in loop if name.startswith("botorch_pkpbo.session")}


def test_the_check_sees_an_offending_import(tmp_path, monkeypatch):
    (tmp_path / "pkg").mkdir()
    (tmp_path / "pkg" / "mod.py").write_text("def f():\n    from planner.drivers import laps\n")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    assert offenders("pkg", ("planner.drivers",)) == ["pkg/mod.py imports planner.drivers"]


def test_the_planner_runs_without_torch():
    code = "import sys, planner.ocp.lap_planner, planner.bank; sys.exit('torch' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], cwd=ROOT).returncode == 0
