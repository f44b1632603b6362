r"""The README's commands, as a newcomer runs them at the repository root."""

import re
import shutil
import subprocess
from pathlib import Path

import pytest

from botorch_pkpbo.methods import DEFAULT_METHOD

ROOT = Path(__file__).resolve().parents[1]


def test_the_readmes_commands_write_only_where_git_ignores():
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("needs the git checkout")
    commands = [line for line in (ROOT / "README.md").read_text().splitlines() if line.startswith(".venv/bin/pkpbo ")]
    outputs = {token for line in commands for token in re.findall(r"\S+\.(?:npz|pkpbo)\b", line)}
    outputs |= {str(Path(name).with_name(Path(name).stem + "-rides")) for name in outputs if name.endswith(".pkpbo")}
    assert commands and outputs
    for path in sorted(outputs):
        ignored = subprocess.run(["git", "check-ignore", "-q", path], cwd=ROOT).returncode == 0
        assert ignored, f"the README's command writes {path}, which git does not ignore"


def test_the_readme_names_the_librarys_default_method():
    named = re.findall(r"The default method\s+`(\w+)`", (ROOT / "README.md").read_text())
    assert named == [DEFAULT_METHOD]
