#!/usr/bin/env bash
# Set up, run the test suite, and build the documentation with warnings as errors.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/python -m pytest "$@"
.venv/bin/python -m sphinx -E -W --keep-going -q -b html docs docs/_build/html
