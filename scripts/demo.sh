#!/usr/bin/env bash
# The main job: set up, then run the end-to-end demo on the embedded defaults
# (the quick mode of the paper's experiment: PK-PBO vs standard PBO vs GLISp).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/pkpbo demo "$@"
