"""One movement from a named model of Table 1 and a posture of Table 2 (``simulate``), through
the per-process cache of solvers (reachlab.ocp.solver.get_solver)."""

from __future__ import annotations

import numpy as np

from reachlab import arm, costs
from reachlab.arm import Subject
from reachlab.errors import ParameterError
from reachlab.modes import Target
from reachlab.ocp.solution import OcpSolution
from reachlab.ocp.solver import get_solver


def simulate(
    model: str = "hybrid",
    posture: str = "P1",
    *,
    subject: Subject | None = None,
    duration: float | None = None,
    weights=None,
    target: str | tuple[float, float] = "bar",
    nodes: int | None = None,
    plane: str = "vertical",
    energy: str = "smooth",
    theta0: np.ndarray | None = None,
    multistart: int = 0,
    max_wall_time: float | None = None,
    transcription: str | None = None,
) -> OcpSolution:
    """Predict one movement: a named model (or weights) from a posture of Table 2.
    ``max_wall_time``: the wall-clock cap of each IPOPT run (s, default ``MAX_WALL_TIME``)."""
    alpha = costs.weights_vector(model, weights)
    post = arm.get_posture(posture)
    if subject is None:
        subject = Subject.from_anthropometry(70.0, 1.76, plane=plane)
    elif plane != subject.plane and plane == "horizontal":
        subject = Subject.from_anthropometry(
            subject.mass, subject.height, upper_arm_length=subject.l1,
            forearm_hand_length=subject.l2, plane="horizontal", viscosity=subject.viscosity,
        )  # fmt: skip
    if isinstance(target, str):
        if target != Target.BAR:
            raise ParameterError(f"target must be 'bar' or a point (x, y), not {target!r}")
        kind, end_point = Target.BAR, None
    else:
        kind, end_point = Target.POINT, (float(target[0]), float(target[1]))
    th0 = post.theta if theta0 is None else np.asarray(theta0, dtype=float)
    T = post.duration if duration is None else float(duration)
    solver = get_solver(kind, nodes, energy, max_wall_time=max_wall_time,
                        transcription=transcription)  # fmt: skip
    sol = solver.solve(alpha, subject, th0, T, end_point=end_point, multistart=multistart)
    sol.model = model if weights is None else (model if model else "custom")
    sol.posture = post.name
    return sol
