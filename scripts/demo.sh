#!/usr/bin/env bash
# The main job: set up, then run the end-to-end demo on the embedded defaults.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/python examples/prior_informed_loop.py "$@"
