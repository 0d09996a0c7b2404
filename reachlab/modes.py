"""What a reach problem is declared with, as types instead of strings compared across files: the
``Target`` a reach ends on and the ``Energy`` realisation of the absolute work's |·|.

Both are ``StrEnum``s, so JSON, the CLI and the API keep their words ("bar", "point", "smooth",
"exact") and a member equals its word; ``of`` turns a word into a member or a ParameterError.
"""

from __future__ import annotations

from enum import StrEnum

from reachlab.errors import ParameterError


class Target(StrEnum):
    BAR = "bar"  # the vertical bar at x = 0.85 L, its height free (the paper's task)
    POINT = "point"  # a fixed end point: each condition's measured mean (Text S2 §3)

    @classmethod
    def of(cls, value: str) -> Target:
        try:
            return cls(value)
        except ValueError:
            raise ParameterError(f"target must be 'bar' or 'point', not {value!r}") from None


class Energy(StrEnum):
    SMOOTH = "smooth"  # the paper's tanh(10 z) z
    EXACT = "exact"  # |z| itself

    @classmethod
    def of(cls, value: str) -> Energy:
        try:
            return cls(value)
        except ValueError:
            raise ParameterError(
                f"energy mode must be 'smooth' or 'exact', not {value!r}"
            ) from None
