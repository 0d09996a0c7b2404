#!/usr/bin/env bash
# README command 1: set up this machine, then run the service with its dashboard on the embedded
# default: SQLite and kombu's filesystem:// transport under ./var (no PostgreSQL, no Redis), local
# Celery workers (one for batch work, one reserved for interactive jobs), demo data.  Prints the
# URL; Ctrl-C stops the API and the workers.
# Settings: REACHLAB_* (backend/settings.py); REACHLAB_HOST / REACHLAB_PORT (127.0.0.1:8000),
# REACHLAB_WORKER_CONCURRENCY (1: the batch worker's processes).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh

export REACHLAB_DATA_DIR="${REACHLAB_DATA_DIR:-./var}"
export REACHLAB_DATABASE_URL="${REACHLAB_DATABASE_URL:-sqlite:///${REACHLAB_DATA_DIR}/reachlab.sqlite}"
export REACHLAB_BROKER_URL="${REACHLAB_BROKER_URL:-filesystem://}"
host="${REACHLAB_HOST:-127.0.0.1}"
port="${REACHLAB_PORT:-8000}"
mkdir -p "$REACHLAB_DATA_DIR"

.venv/bin/alembic upgrade head
.venv/bin/python -m backend.demo

pids=()
stop() {
  trap - INT TERM EXIT
  # Each child runs in its own session (setsid): signal its whole group (celery's pool too).
  for pid in "${pids[@]}"; do kill -TERM -- "-$pid" 2>/dev/null || true; done
  # 10 s by the clock, not a count of sleeps (each a fork, slow on a loaded machine)
  local until=$((SECONDS + 10))
  while [ "$SECONDS" -lt "$until" ]; do
    alive=0
    for pid in "${pids[@]}"; do kill -0 -- "-$pid" 2>/dev/null && alive=1; done
    [ "$alive" = 0 ] && break
    sleep 0.2
  done
  for pid in "${pids[@]}"; do kill -KILL -- "-$pid" 2>/dev/null || true; done
  wait 2>/dev/null || true
  echo "reachlab stopped"
}
trap stop INT TERM EXIT

# Two workers: the demo study (batch) must not hold up a user's simulate (interactive), and a
# stream of interactive jobs must not starve the study's last part.
REACHLAB_WORKER_QUEUES=batch setsid .venv/bin/celery -A worker.celery_app worker --loglevel INFO \
  --concurrency "${REACHLAB_WORKER_CONCURRENCY:-1}" --hostname "local@%h" \
  --logfile "$REACHLAB_DATA_DIR/worker.log" &
pids+=($!)
REACHLAB_WORKER_QUEUES=interactive setsid .venv/bin/celery -A worker.celery_app worker \
  --loglevel INFO --concurrency 1 --hostname "local-interactive@%h" \
  --logfile "$REACHLAB_DATA_DIR/worker-interactive.log" &
pids+=($!)
setsid .venv/bin/uvicorn backend.main:app --host "$host" --port "$port" --log-level warning &
pids+=($!)

echo "${pids[@]}" > "$REACHLAB_DATA_DIR/serve.pids"  # process groups of the workers and the API
url="http://${host}:${port}/"
for _ in $(seq 120); do
  if .venv/bin/python -c "import sys, urllib.request; urllib.request.urlopen(sys.argv[1], timeout=2)" \
    "${url}health" 2>/dev/null; then
    echo "reachlab is running at ${url} (API schema ${url}openapi.json); Ctrl-C stops it"
    .venv/bin/python -m backend.demo --start-study "$url" || echo "serve.sh: demo study not started" >&2
    break
  fi
  for pid in "${pids[@]}"; do
    kill -0 "$pid" 2>/dev/null || { echo "serve.sh: a process exited during start-up" >&2; exit 1; }
  done
  sleep 0.5
done
# Run until Ctrl-C, or until the API or a worker exits on its own.
wait -n "${pids[@]}" || true
