#!/usr/bin/env bash
# Creates .venv and installs reachlab with the service and test extras at the exact versions of
# requirements.lock (what the tests passed with; pyproject.toml has the ranges), and the
# JavaScript linter of package-lock.json into node_modules; idempotent and quick when nothing
# changed.  Sourced by scripts/test.sh and scripts/serve.sh.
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
# eslint for scripts/test.sh (the service itself needs no Node.js)
if [ -f package-lock.json ] && { [ ! -f node_modules/.package-lock.json ] ||
  [ package-lock.json -nt node_modules/.package-lock.json ]; }; then
  if command -v npm >/dev/null; then
    npm ci --no-audit --no-fund --loglevel=error
  else
    echo "setup.sh: npm not found: the JavaScript lint of scripts/test.sh will not run" >&2
  fi
fi
