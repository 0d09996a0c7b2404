"""The Celery app: ``celery -A worker.celery_app worker``.

Reliability settings (engineering notes): late acks plus reject-on-worker-lost so that a killed
task is redelivered, prefetch 1 for long tasks, a hard time limit below the broker's visibility
timeout (no second delivery of a task that is still running), and a stale-job sweeper, slower
than both, running in every worker (``worker.sweeper``).  No result backend: the jobs table holds
status, progress and results.
"""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any

from celery import Celery, signals
from kombu import Queue

from backend.settings import Settings, get_settings


def broker_options(settings: Settings) -> dict[str, Any]:
    if settings.broker_url.startswith("filesystem"):
        # kombu's filesystem transport: one folder of message files shared by API and worker.
        folder = settings.broker_folder.resolve()
        for sub in ("queue", "processed"):
            (folder / sub).mkdir(parents=True, exist_ok=True)
        return {
            "data_folder_in": str(folder / "queue"),
            "data_folder_out": str(folder / "queue"),
            "processed_folder": str(folder / "processed"),
            "store_processed": False,
            "polling_interval": 0.2,
        }
    return {
        "visibility_timeout": settings.visibility_timeout,
        "socket_connect_timeout": 3,
        "socket_timeout": 10,
    }


def make_app(settings: Settings | None = None) -> Celery:
    settings = settings or get_settings()
    app = Celery("reachlab", broker=settings.broker_url, include=["worker.tasks"])
    app.conf.update(
        broker_transport_options=broker_options(settings),
        broker_connection_retry_on_startup=True,
        broker_connection_timeout=3,
        # Two lanes (backend.dispatch.lane): a worker consumes REACHLAB_WORKER_QUEUES' lanes.
        task_default_queue=settings.queue_name("interactive"),
        task_queues=[Queue(name, routing_key=name) for name in settings.consumed_queues],
        task_serializer="json",
        accept_content=["json"],
        task_ignore_result=True,
        result_backend=None,
        task_acks_late=True,
        task_reject_on_worker_lost=True,
        # No soft limit: its exception can land in the middle of a database call (seen: a
        # psycopg connection left mid-query).  Long library calls stop through should_stop at
        # a deadline instead (worker.tasks); the hard limit is the backstop.
        task_time_limit=settings.task_time_limit,
        worker_prefetch_multiplier=1,
        worker_send_task_events=False,
        # Publishing while the broker is down must not hang an API request: the job row is
        # committed already and the sweeper enqueues it once the broker is back.
        task_publish_retry_policy={
            "max_retries": 2,
            "interval_start": 0,
            "interval_step": 0.5,
            "interval_max": 1,
        },
        broker_pool_limit=10,
        timezone="UTC",
    )
    return app


app = make_app()


# When this worker's main process started, before it consumed anything: parts under its node
# name that started earlier are a previous incarnation's (worker.sweeper.recover_own).
_booted_at: list[datetime] = []


@signals.worker_init.connect
def _note_boot(**_: Any) -> None:
    _booted_at.append(datetime.now(UTC))


@signals.worker_ready.connect
def _start_sweeper(sender: Any = None, **_: Any) -> None:
    from worker.sweeper import start_sweeper_thread

    start_sweeper_thread(app, getattr(sender, "hostname", None), min(_booted_at, default=None))


@signals.worker_process_init.connect
def _fresh_engine(**_: Any) -> None:
    # The parent's pooled connections must not be shared with a forked child.
    from backend import db

    db.dispose_inherited()
