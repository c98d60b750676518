#!/usr/bin/env bash
# Set up a virtual environment with the docs extras and build the user guide to
# docs/_build/html; warnings are errors (tutorials in docs/tutorials/ are executed).
# The built pages display offline: MathJax is served from them (django-static-mathjax).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PY" -m venv .venv
.venv/bin/python -m pip install -q -c scripts/constraints.txt -e '.[docs]'
rm -rf docs/_build docs/generated docs/auto_tutorials  # a fresh build reports every warning
MPLBACKEND=Agg .venv/bin/python -m sphinx -W --keep-going -b html docs docs/_build/html "$@"
# the pages must display offline: no script, stylesheet or font from the network
if grep -rlE '<(script|link)[^>]+(src|href)="(https?:)?//' docs/_build/html --include='*.html'; then
    echo "error: the pages above load files from the network" >&2
    exit 1
fi
echo "built docs/_build/html/index.html"
