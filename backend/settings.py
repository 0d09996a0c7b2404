"""The one settings module of the service (pydantic-settings, environment prefix ``REACHLAB_``).

Every process (API, worker, migrations, scripts) reads its configuration here.  Defaults are the
embedded mode: SQLite under ``./var`` and kombu's ``filesystem://`` transport, so the service runs
with no database or broker server.  Deployment and tests set ``REACHLAB_DATABASE_URL`` to
PostgreSQL and ``REACHLAB_BROKER_URL`` to Redis.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from pydantic import Field, field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

MIN_TOKEN = 32  # characters of REACHLAB_API_TOKEN (a new key's secret has 47)


class Settings(BaseSettings):
    # hide_input_in_errors: a refused REACHLAB_API_TOKEN is not printed in the start-up error
    model_config = SettingsConfigDict(
        env_prefix="REACHLAB_", extra="ignore", hide_input_in_errors=True
    )

    database_url: str = "sqlite:///./var/reachlab.sqlite"
    broker_url: str = "filesystem://"
    # A bootstrap admin key (keys proper: reachlab-admin keys create); see backend/auth.py.
    # At least MIN_TOKEN characters (a guessable admin key is refused at start-up); empty: unset.
    api_token: str | None = None
    # Failed authentications (an unknown or revoked key) one client address may make per
    # auth_failure_window s in one API process; past them its requests with a key are a 429
    # with Retry-After, not looked at (a flood of made-up keys costs a counter each).
    auth_failure_limit: int = Field(default=30, ge=1)
    auth_failure_window: float = Field(default=60.0, gt=0)
    # Refuse to start the API with no token and no key (the Dockerfile and compose set it).
    require_auth: bool = False
    max_upload_bytes: int = Field(default=50 * 1024 * 1024, gt=0)
    data_dir: Path = Path("./var")
    # Each API process runs its routes' DB work (queries and serialisation) on at most
    # db_threads threads at once and keeps as many pool connections open.  Few: one process
    # runs one thread of Python at a time, so more threads only take turns with the event
    # loop (16 starved it: /health took seconds in a crowd); the rest of a crowd waits for a
    # turn, where waiting costs nothing, is bounded (db_wait) and is cancelled with its client.
    db_threads: int = Field(default=4, ge=1, le=200)
    db_pool_overflow: int = Field(default=4, ge=0, le=200)
    # Uploads, every format, are parsed in reader processes (backend.sandbox): a damaged file
    # that crashes native code (ezc3d), allocates without bound or spins costs a 422, not the
    # API. Each process gets reader_memory_mb of address space (a 50 MB C3D needs ~750 MB in
    # ezc3d), reader_cpu_seconds + reader_cpu_per_mb x MB of CPU time per file (measured: the
    # 2.2 MB C3D reads in 0.07 s of CPU, a 60 MB CSV in 2.7 s, 0.045 s/MB: ten times that) and
    # reader_time_limit s of wall clock at most; an upload finding every reader busy for
    # reader_wait s (a queue of good files clears in far less: 0.02 s of CPU each) is a 503
    # with Retry-After.  0 processes parses in the API process
    # (unprotected).
    reader_processes: int = Field(default=2, ge=0, le=32)
    reader_memory_mb: int = Field(default=2048, ge=256)
    reader_time_limit: float = Field(default=120.0, gt=0)
    reader_cpu_seconds: float = Field(default=2.0, ge=1.0)
    reader_cpu_per_mb: float = Field(default=0.5, ge=0.0)
    reader_wait: float = Field(default=2.0, ge=0.0, le=60.0)
    # The longest a request waits for its turn at the database before a 503 + Retry-After (s).
    db_wait: float = Field(default=5.0, gt=0, le=600)
    # Celery queue base name: tests give each session its own so parallel runs cannot steal
    # tasks.  Jobs go to ``<queue>.interactive`` or ``<queue>.batch`` (backend.dispatch), and a
    # worker consumes the lanes in worker_queues: a worker reserved for interactive work is what
    # keeps a 3-second simulate from waiting behind an hour of study parts.
    queue: str = "reachlab"
    worker_queues: str = Field(
        default="interactive,batch", pattern=r"^(interactive|batch)(,(interactive|batch))?$"
    )

    # Reliability chain (engineering notes, celery#3541/#5935): a task is killed after
    # task_time_limit, so it never runs past the broker's visibility_timeout (no double delivery
    # of a live task), and the sweeper only re-enqueues a job silent for longer than both.
    task_time_limit: int = Field(default=3300, gt=0)
    visibility_timeout: int = Field(default=3600, gt=0)
    stale_after: int = Field(default=3900, gt=0)
    sweep_interval: float = Field(default=30.0, gt=0)
    max_attempts: int = Field(default=3, ge=1)
    # A running part's heartbeat (worker.heartbeat): written every heartbeat_interval s from a
    # thread of the process running it; the sweeper re-sends a part whose heartbeat is
    # part_stale_after s old (its worker died: kill -9, power loss), whatever the time limit.
    # Nine missed beats: the beat thread keeps its pace during a solve (CasADi releases the GIL
    # inside IPOPT: gaps under 0.1 s measured over a 7 s solve), so 45 s of silence is a dead
    # worker, not a busy one.
    heartbeat_interval: float = Field(default=5.0, gt=0)
    part_stale_after: float = Field(default=45.0, gt=0)
    # IPOPT cannot be interrupted by a soft time limit: each solve gets its own wall-clock cap.
    solve_max_wall_time: float = Field(default=600.0, gt=0)

    # Demo data (scripts/serve.sh): a synthetic study like the paper's protocol (reachlab.synth)
    # of demo_subjects x 5 postures x demo_trials files, and whether to start its study job.
    demo_subjects: int = Field(default=6, ge=0, le=50)
    demo_trials: int = Field(default=4, ge=1, le=50)
    demo_study_job: bool = True

    @field_validator("api_token")
    @classmethod
    def _strong_token(cls, v: str | None) -> str | None:
        if not v:
            return None  # docker-compose passes an unset variable as ""
        if len(v) < MIN_TOKEN:
            raise ValueError(
                f"REACHLAB_API_TOKEN has {len(v)} characters; an admin key needs at least "
                f"{MIN_TOKEN} (make one: python -c 'import secrets; "
                "print(secrets.token_urlsafe(32))')"
            )
        return v

    @model_validator(mode="after")
    def _ordered_timeouts(self) -> Settings:
        if not (self.task_time_limit < self.visibility_timeout < self.stale_after):
            raise ValueError(
                "need REACHLAB_TASK_TIME_LIMIT < REACHLAB_VISIBILITY_TIMEOUT < "
                f"REACHLAB_STALE_AFTER, got {self.task_time_limit} / "
                f"{self.visibility_timeout} / {self.stale_after}"
            )
        # Several beats missed before a part counts as lost, and looked at in time.
        stale = self.part_stale_after
        if 3 * self.heartbeat_interval > stale or self.sweep_interval >= stale:
            raise ValueError(
                "need 3 x REACHLAB_HEARTBEAT_INTERVAL <= REACHLAB_PART_STALE_AFTER and "
                "REACHLAB_SWEEP_INTERVAL < REACHLAB_PART_STALE_AFTER, got "
                f"{self.heartbeat_interval} / {self.part_stale_after} / {self.sweep_interval}"
            )
        return self

    def queue_name(self, lane: str) -> str:
        """The Celery queue of a lane ("interactive" or "batch")."""
        return f"{self.queue}.{lane}"

    @property
    def consumed_queues(self) -> list[str]:
        """The queues a worker started with these settings consumes."""
        return [self.queue_name(lane) for lane in dict.fromkeys(self.worker_queues.split(","))]

    @property
    def broker_folder(self) -> Path:
        """Where the ``filesystem://`` transport keeps its message files."""
        return self.data_dir / "broker"

    @property
    def is_sqlite(self) -> bool:
        return self.database_url.startswith("sqlite")


@lru_cache
def get_settings() -> Settings:
    return Settings()
