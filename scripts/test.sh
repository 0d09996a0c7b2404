#!/usr/bin/env bash
# README command 2: install, start the services the tests use, lint (Python, then the dashboard's
# JavaScript), build the documentation site (its tutorials run: a failing example, a broken link
# or a missing reference fails here), test; the 25 slowest tests are listed at the end.
# REACHLAB_SKIP_DOCS=1 skips the site's build (for a quick targeted run:
# `REACHLAB_SKIP_DOCS=1 bash scripts/test.sh tests/ocp -x`).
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
if [ "${REACHLAB_SKIP_DOCS:-0}" != 1 ]; then
  start=$SECONDS
  NO_MKDOCS_2_WARNING=1 .venv/bin/mkdocs build --strict --quiet
  echo "docs: mkdocs build --strict passed in $((SECONDS - start)) s (site/index.html)"
fi
.venv/bin/python -m pytest --durations=25 "$@"
