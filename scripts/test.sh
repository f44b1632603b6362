#!/usr/bin/env bash
# Set up, lint and type-check (ruff, mypy: configured in pyproject.toml), run the test
# suite, and build the documentation with warnings as errors.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/ruff check .
.venv/bin/ruff format --check .
.venv/bin/mypy
.venv/bin/python -m pytest "$@"
.venv/bin/python -m sphinx -E -W --keep-going -q -b html docs docs/_build/html
