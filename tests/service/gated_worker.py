"""``celery -A tests.service.gated_worker worker``: the real worker (``worker.celery_app``) whose
simulate parts first wait until the file named by ``HB_GATE`` exists.

The heartbeat test kills a worker in the middle of a part: with the gate, the part lasts as long
as the test wants (its heartbeat beats all the while), not as long as a solve happens to take on
the machine of the day.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

from worker.celery_app import app
from worker.runners import KINDS

_simulate = KINDS["simulate"]


def _gated(*args: Any, **kwargs: Any) -> dict[str, Any]:
    gate = Path(os.environ["HB_GATE"])
    while not gate.exists():
        time.sleep(0.05)
    return _simulate(*args, **kwargs)


KINDS["simulate"] = _gated

__all__ = ["app"]
