"""Declared cost terms: a residual r(point) and an activation a(r), Crocoddyl's shape.

A term adds ``weight · ∫₀ᵀ a(r(t)) dt`` (a *running* term) or ``weight · a(r(t_v))`` at the time
``t_v = at · T`` (a *point* term, e.g. a via-point) to the objective of the eight costs.  The
residual is a function of the symbols at one point of the trajectory (:class:`Point`), written
once on CasADi SX; the transcription decides how a point is realised (a collocation point for a
running term, the interval's collocation polynomial evaluated at ``t_v`` for a point term), so a
user adds a term without touching the transcription::

    solver = OcpSolver("bar", extra_terms=(via_point(0.55, 0.25, at=0.5, weight=1e4),))

Point terms see the state only (``accel``, ``jerk``, ``u`` are None there).  A solution's
``cost``/``costs`` stay those of the eight costs; the terms' unweighted values are in
``certificate["extra_terms"]`` (multistart still ranks starts by the eight-cost total).  The
eight costs of Berret et al. are declared the same way (reachlab.costs.COSTS), with the same
``Point`` and activations.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca

from reachlab import arm, costs
from reachlab.costs import Point
from reachlab.errors import ParameterError

# the activations a user term may use (the absolute work's "abs" needs the transcription's
# realisation, the geodesic's "sqrt_eps" a non-negative residual: the eight costs only)
USER_ACTIVATIONS = ("square", "identity")
ACTIVATIONS: dict[str, Callable[[ca.SX], ca.SX]] = {
    name: costs.ACTIVATIONS[name] for name in USER_ACTIVATIONS
}


@dataclass(frozen=True)
class CostTerm:
    name: str
    residual: Callable[[Point], ca.SX]
    activation: str = "square"
    weight: float = 1.0
    at: float | None = None  # None: running term; else a point term at t = at · T

    def __post_init__(self) -> None:
        if self.activation not in ACTIVATIONS:
            raise ParameterError(
                f"activation must be one of {', '.join(ACTIVATIONS)}, not {self.activation!r}"
            )
        if not (self.weight >= 0 and self.weight < float("inf")):
            raise ParameterError(f"weight of term {self.name!r} must be finite and >= 0")
        if self.at is not None and not 0.0 < self.at <= 1.0:
            raise ParameterError(f"term {self.name!r}: 'at' must be in (0, 1], not {self.at}")

    def value(self, point: Point) -> ca.SX:
        """The activated residual a(r(point)), unweighted."""
        return ACTIVATIONS[self.activation](self.residual(point))


def via_point(x: float, y: float, at: float, weight: float = 1.0) -> CostTerm:
    """``weight · ‖hand(at · T) − (x, y)‖²`` (m²): pass near (x, y) at the given time fraction."""
    target = ca.DM([float(x), float(y)])
    return CostTerm(
        f"via_point({x:g},{y:g})@{at:g}", lambda pt: pt.hand - target, "square", weight, at
    )


def explicit_point(prm: arm.ArmParams, q: ca.SX, u: ca.SX) -> Point:
    """A point whose θ̈ and θ⃛ follow from the forward dynamics (no implicit variables)."""
    q0, u0 = ca.SX.sym("q", 8), ca.SX.sym("u", 2)
    f = costs.dynamics(prm, q0, u0)
    aj = ca.vertcat(f[2:4], ca.jtimes(f[2:4], q0, f))
    aj = ca.substitute(aj, ca.vertcat(q0, u0), ca.vertcat(q, u))
    return Point(q=q, prm=prm, u=u, accel=aj[0:2], jerk=aj[2:4])
