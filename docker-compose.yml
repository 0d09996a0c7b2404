# Deployment: PostgreSQL + Redis, migrations first, then the API; the two kinds of worker scale
# separately:
#   docker compose up -d --scale worker=N --scale worker-interactive=M
# `worker` takes batch work (study parts, bootstrap resamples), `worker-interactive` what a user
# waits for (simulate, compare, a single ioc), so a long study never delays a short job.
# Settings are backend/settings.py's REACHLAB_* variables (shared block below).  Keep
# REACHLAB_TASK_TIME_LIMIT < REACHLAB_VISIBILITY_TIMEOUT < REACHLAB_STALE_AFTER.
x-reachlab-env: &reachlab-env
  REACHLAB_DATABASE_URL: postgresql+psycopg://reachlab:reachlab@postgres:5432/reachlab
  REACHLAB_BROKER_URL: redis://redis:6379/0
  REACHLAB_DATA_DIR: /app/var
  REACHLAB_MAX_UPLOAD_BYTES: "52428800"
  # A bootstrap admin key; or leave it empty and make keys with
  #   docker compose run --rm api reachlab-admin keys create --scope admin --name NAME
  # The API refuses to start with neither (REACHLAB_REQUIRE_AUTH): its port is published.
  REACHLAB_API_TOKEN: ${REACHLAB_API_TOKEN:-}
  REACHLAB_REQUIRE_AUTH: "true"
  REACHLAB_TASK_TIME_LIMIT: "3300"
  REACHLAB_VISIBILITY_TIMEOUT: "3600"
  REACHLAB_STALE_AFTER: "3900"
  REACHLAB_SWEEP_INTERVAL: "30"

services:
  postgres:
    image: postgres:15
    environment:
      POSTGRES_USER: reachlab
      POSTGRES_PASSWORD: reachlab
      POSTGRES_DB: reachlab
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U reachlab -d reachlab"]
      interval: 5s
      timeout: 3s
      retries: 20

  redis:
    image: redis:7
    command: ["redis-server", "--appendonly", "yes"]
    volumes:
      - redisdata:/data
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 3s
      retries: 20

  migrate:
    build: .
    command: ["alembic", "upgrade", "head"]
    environment: *reachlab-env
    depends_on:
      postgres:
        condition: service_healthy
    restart: "no"

  api:
    build: .
    # Two processes: requests are CPU-bound Python (one core each); each keeps its own answers
    # in memory (backend/cache.py) and holds db_threads + 1 database connections.
    command: ["uvicorn", "backend.main:app", "--host", "0.0.0.0", "--port", "8000",
              "--workers", "2"]
    environment: *reachlab-env
    ports:
      - "8000:8000"
    depends_on:
      migrate:
        condition: service_completed_successfully
      redis:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "curl", "-fsS", "http://127.0.0.1:8000/health"]
      interval: 10s
      timeout: 5s
      retries: 10
    restart: unless-stopped

  worker: &worker
    build: .
    # One process per container (IPOPT is best parallelised with processes); scale with
    # --scale worker=N.  The node name must be unique: %h is the container's hostname.
    command: ["celery", "-A", "worker.celery_app", "worker", "--loglevel", "INFO",
              "--concurrency", "1", "--hostname", "worker@%h"]
    environment:
      <<: *reachlab-env
      REACHLAB_WORKER_QUEUES: batch
    depends_on:
      migrate:
        condition: service_completed_successfully
      redis:
        condition: service_healthy
    healthcheck:
      test: ["CMD-SHELL", "celery -A worker.celery_app inspect ping -d worker@$$HOSTNAME -t 5"]
      interval: 30s
      timeout: 15s
      retries: 5
    restart: unless-stopped

  worker-interactive:
    <<: *worker
    command: ["celery", "-A", "worker.celery_app", "worker", "--loglevel", "INFO",
              "--concurrency", "1", "--hostname", "interactive@%h"]
    environment:
      <<: *reachlab-env
      REACHLAB_WORKER_QUEUES: interactive
    healthcheck:
      test: ["CMD-SHELL", "celery -A worker.celery_app inspect ping -d interactive@$$HOSTNAME -t 5"]
      interval: 30s
      timeout: 15s
      retries: 5

volumes:
  pgdata:
  redisdata:
