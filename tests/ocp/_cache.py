"""Solutions shared between the OCP tests: solves are deterministic, so each distinct call is
made once per session (keeps the folder within its time budget)."""

from __future__ import annotations

import functools

from reachlab.ocp import simulate


@functools.cache
def _cached(model: str, posture: str, frozen: tuple):
    return simulate(model, posture, **dict(frozen))


def cached_simulate(model: str, posture: str, **kwargs):
    return _cached(model, posture, tuple(sorted(kwargs.items())))
