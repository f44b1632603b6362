r"""The command-line arguments each example runs with when the docs' gallery executes it:
quick settings (a full run is too slow for every build), outputs to the build folder."""

from __future__ import annotations

from pathlib import Path
from typing import Any

OUTPUTS = Path(__file__).resolve().parent / "_build" / "gallery_outputs"

ARGUMENTS = {
    "prior_informed_loop.py": ["--iterations", "8", "--output", str(OUTPUTS / "prior_informed_loop.csv")],
    "ax_preference.py": ["--answers", "8", "--output", str(OUTPUTS / "ax_preference.csv")],
    "full_pipeline.py": ["--fast"],
    "passenger_session.py": ["--fast"],
}


def reset_argv(gallery_conf: dict[str, Any], script_vars: dict[str, Any]) -> list[str]:
    r"""``sys.argv[1:]`` for the example ``script_vars["src_file"]`` (sphinx-gallery's hook)."""
    OUTPUTS.mkdir(parents=True, exist_ok=True)
    return ARGUMENTS.get(Path(script_vars["src_file"]).name, [])
