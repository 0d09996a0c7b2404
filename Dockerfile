# One image for the api, the worker and the one-shot migration (docker-compose.yml).
# Plotly's partial bundle for the dashboard (package.json's dependency; not the lint tools).
FROM node:20-slim AS plotly
WORKDIR /vendor
COPY package.json package-lock.json ./
RUN npm ci --omit=dev --no-audit --no-fund --loglevel=error

FROM python:3.11-slim
ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1
# The image serves on 0.0.0.0: the API refuses to start without an API key (backend/auth.py).
ENV REACHLAB_REQUIRE_AUTH=true
WORKDIR /app
# curl for the compose health checks.
RUN apt-get update && apt-get install -y --no-install-recommends curl \
    && rm -rf /var/lib/apt/lists/*
COPY pyproject.toml README.md requirements.lock ./
COPY reachlab ./reachlab
COPY backend ./backend
COPY worker ./worker
# the exact versions the tests passed with (requirements.lock; pyproject.toml has the ranges)
RUN pip install -c requirements.lock ".[service]"
COPY migrations ./migrations
COPY alembic.ini ./
COPY frontend ./frontend
COPY --from=plotly /vendor/node_modules/plotly.js-basic-dist-min ./node_modules/plotly.js-basic-dist-min
RUN useradd --create-home reachlab && mkdir -p /app/var && chown reachlab /app/var
USER reachlab
EXPOSE 8000
CMD ["uvicorn", "backend.main:app", "--host", "0.0.0.0", "--port", "8000"]
