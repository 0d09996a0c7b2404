#!/usr/bin/env bash
# README command 2: install, start the services the tests use, lint (Python, then the dashboard's
# JavaScript), test; the 25 slowest tests are listed at the end.
#   bash scripts/test.sh --fast    the core tier (README "Test tiers"): no slow, service or
#                                  browser test, so no PostgreSQL, Redis or chromium needed
set -euo pipefail
cd "$(dirname "$0")/.."
if [ "${1:-}" = "--fast" ]; then
  shift
  bash scripts/setup.sh
  .venv/bin/ruff check .
  node_modules/.bin/eslint frontend
  exec .venv/bin/python -m pytest -m "not slow and not service and not browser" "$@"
fi
bash scripts/setup.sh
bash scripts/services.sh
.venv/bin/ruff check .
node_modules/.bin/eslint frontend
.venv/bin/python -m pytest --durations=25 "$@"
