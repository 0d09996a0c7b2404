#!/usr/bin/env bash
# README command 2: install, start the services the tests use, lint (Python, then the dashboard's
# JavaScript), test.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
bash scripts/services.sh
.venv/bin/ruff check .
node_modules/.bin/eslint frontend
.venv/bin/python -m pytest "$@"
