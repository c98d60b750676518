#!/usr/bin/env bash
# Set up a virtual environment and run the main job (the demo).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PY" -m venv .venv
.venv/bin/python -m pip install -q -c scripts/constraints.txt -e .
# set-up, not the demo: compile the motor identification kernel once (tens of seconds on
# a fresh install, with a message; a cache load of well under a second afterwards)
.venv/bin/python -m bingham_bayes.pmlsm._kernel_cache
.venv/bin/python -m bingham_bayes demo "$@"
