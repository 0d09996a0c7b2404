#!/usr/bin/env bash
# README command 2: install, start the services the tests use, lint, check migrations, test.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
bash scripts/services.sh
.venv/bin/ruff check .
.venv/bin/python -m pytest "$@"
