"""The hook through which a host process runs this library's readers in isolated processes.

The library reads in the calling process unless a runner is installed (``install``): the API
installs its reader sandbox (``backend.sandbox``), whose children a crash or a runaway
allocation cannot take down; the readers then call ``run("module:function", ...)`` and handle
``ReaderFailure``.  The errors a runner raises are declared here so the readers need no backend.
"""

from __future__ import annotations

import importlib
from typing import Any, Protocol

from reachlab.errors import ReachlabError


class Runner(Protocol):
    def call(self, target: str, *args: Any, size: int = 0) -> Any: ...


class ReadersBusy(ReachlabError):
    """Every reader process was busy for the sandbox's ``wait``: try again shortly.  Not the
    input's fault, but a ReachlabError so that it passes through every reader's and the
    analysis's "anything else is the file's fault" net; the API answers it with a 503."""


class ReaderFailure(Exception):
    """A sandboxed call that did not return.  ``raised`` is the name of the exception type the
    function raised in the child (its message is the text), None when the child died or was
    stopped (crash, memory or time limit)."""

    def __init__(self, message: str, *, raised: str | None = None) -> None:
        super().__init__(message)
        self.raised = raised


_current: Runner | None = None


def install(box: Runner | None) -> Runner | None:
    """Make ``box`` the sandbox readers of this process use (None: run in-process); returns
    the one it replaces."""
    global _current
    previous, _current = _current, box
    return previous


def current() -> Runner | None:
    return _current


def run(target: str, *args: Any, size: int = 0) -> Any:
    """``module:function(*args)`` in the installed sandbox, or here when there is none."""
    box = _current
    if box is not None:
        return box.call(target, *args, size=size)
    module, name = target.split(":")
    return getattr(importlib.import_module(module), name)(*args)
