#!/usr/bin/env bash
# Creates .venv and installs reachlab with the service and test extras at the exact versions of
# requirements.lock (what the tests passed with; pyproject.toml has the ranges), idempotent and
# quick when nothing changed.  Sourced by scripts/test.sh and scripts/serve.sh.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
stamp=.venv/.reachlab-installed
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ] || [ requirements.lock -nt "$stamp" ]; then
  .venv/bin/python -m pip install -q -c requirements.lock pip
  .venv/bin/python -m pip install -q -c requirements.lock -e ".[dev]"
  touch "$stamp"
fi
