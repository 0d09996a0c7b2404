"""Direct optimal control of the reaching arm (science.md §3-5).

``problem`` states the continuous OCP, ``collocation`` (Radau collocation) and ``shooting``
(multiple shooting) transcribe it, ``solver`` runs IPOPT or FATROP and the solve strategy,
``api`` simulates a named model, ``solution`` is its result and serialisation,
``terms`` declares extra cost terms (residual + activation), ``certificate`` checks optimality
conditions, ``sensitivity`` differentiates a solution with respect to the weights (for the IOC).
"""

from reachlab.ocp.api import simulate
from reachlab.ocp.sensitivity import angles_at, path_jacobian
from reachlab.ocp.solver import DEFAULT_NODES, OcpSolution, OcpSolver, get_solver

__all__ = [
    "DEFAULT_NODES",
    "OcpSolution",
    "OcpSolver",
    "angles_at",
    "get_solver",
    "path_jacobian",
    "simulate",
]
