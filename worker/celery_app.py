"""The Celery entry point: ``celery -A worker.celery_app worker``.

The app itself (its reliability settings, the lanes) is ``backend.dispatch``'s, shared with the
API that enqueues; this module adds what only a worker process does: start the stale-job sweeper
(``worker.sweeper``) and drop connection pools inherited across a fork.
"""

from __future__ import annotations

from typing import Any

from celery import signals

from backend.dispatch import celery_app

app = celery_app()


@signals.worker_ready.connect
def _start_sweeper(sender: Any = None, **_: Any) -> None:
    from worker.sweeper import start_sweeper_thread

    start_sweeper_thread(getattr(sender, "hostname", None))


@signals.worker_process_init.connect
def _fresh_engine(**_: Any) -> None:
    # The parent's pooled connections must not be shared with a forked child.
    from backend import db

    db.dispose_inherited()
