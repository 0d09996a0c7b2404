"""Exception types raised by reachlab.

Every error a user can cause (a bad file, a bad argument) is a ``ReachlabError`` whose message
names the file and, where known, the line or marker.  The API turns them into 4xx responses and
the CLI into one line on stderr.
"""

from __future__ import annotations

from pathlib import Path


class ReachlabError(Exception):
    """Base class of every error reachlab raises on purpose."""


class InputError(ReachlabError):
    """A recording that cannot be read or used.

    ``source`` is the file name (or a label for in-memory data); ``line`` and ``marker`` narrow
    down where the problem is, when known.
    """

    def __init__(
        self,
        source: str | Path | None,
        problem: str,
        *,
        line: int | None = None,
        marker: str | None = None,
    ) -> None:
        self.source = str(source) if source is not None else None
        self.problem = problem
        self.line = line
        self.marker = marker
        where = self.source or "<input>"
        if line is not None:
            where += f", line {line}"
        if marker is not None:
            where += f", marker {marker!r}"
        super().__init__(f"{where}: {problem}")

    def __reduce__(self) -> tuple:
        # picklable with its keywords, so errors cross process pools and Celery intact
        return (
            _rebuild_input_error,
            (type(self), self.source, self.problem, self.line, self.marker),
        )


class MarkerMapError(InputError):
    """The shoulder/elbow/fingertip markers cannot be identified."""


class ParameterError(ReachlabError, ValueError):
    """An argument (model name, posture, weight, ...) that is not valid."""


def _rebuild_input_error(
    cls: type[InputError], source: str | None, problem: str, line: int | None, marker: str | None
) -> InputError:
    return cls(source, problem, line=line, marker=marker)
