"""Exact first-order sensitivity of an inner OCP solution with respect to the weights α.

At a KKT point of ``min_w f(w, p)  s.t.  g(w, p) = 0 (+ active inequalities and bounds)`` the
implicit function theorem gives dw/dp from

    [H   Jᵀ] [dw]     [∂(∇w f)/∂p · dp]
    [J   0 ] [dλ] = − [      0        ]      (g does not depend on the weights)

with H the Hessian of the Lagrangian f + λᵀg plus the bounds' primal-dual diagonal
Σ = |λx| / distance of IPOPT's barrier solution (see ``weight_derivative``) and the fixed
variables removed.
The weights enter p directly and through the objective normalisation 1/Σ αi typical(Ci).
The states are interpolated linearly from w, so dθ(t)/dα follows from the same interpolation and
the fingertip path's Jacobian from the arm's kinematic Jacobian.  One sparse factorisation per
condition replaces 8 finite-difference OCP solves.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from reachlab.arm import Subject, fingertip_jacobian
from reachlab.costs import N_COSTS, TYPICAL_COST
from reachlab.ocp import problem as pb
from reachlab.ocp.collocation import DEGREE, Transcription, lagrange_basis
from reachlab.ocp.solver import OcpSolution, OcpSolver


def _functions(solver: OcpSolver) -> tuple[ca.Function, ca.Function, ca.Function]:
    """The NLP's own derivative functions (built by nlpsol already: nothing to compile), from
    the IPOPT instance with every cost active: dw/dα needs each cost's gradient, weighted or
    not (the transcription's NLP, whichever backend solved it)."""
    nlp = solver._instance("cold", backend="ipopt")
    return (
        nlp.get_function("nlp_hess_l"),
        nlp.get_function("nlp_jac_g"),
        nlp.get_function("nlp_grad_f"),
    )


def _scipy(m: ca.DM) -> sp.csc_matrix:
    m = ca.DM(m)
    rows, cols = m.sparsity().get_triplet()
    return sp.csc_matrix((np.asarray(m.nonzeros()).ravel(), (rows, cols)), shape=m.shape)


def _state_rows(tr: Transcription) -> np.ndarray:
    """Indices into w of the states at node_times order, (3N+1, 8)."""
    rows = []
    for k in range(tr.nodes):
        rows.append(tr.index("X", k))
        rows.extend(tr.index("Z", k, j) for j in range(1, DEGREE))
    rows.append(tr.index("X", tr.nodes))
    return np.array(rows)


def _angles(tr: Transcription, w: np.ndarray, duration: float, t: np.ndarray) -> np.ndarray:
    """θ(t) (len(t), 2, ...) interpolated by the collocation polynomials (shooting: its own
    interpolant); linear in w.

    ``w`` may carry trailing columns (then each column is interpolated).
    """
    if hasattr(tr, "angles"):
        return tr.angles(w, duration, t)
    n, d = tr.nodes, DEGREE
    s = np.clip(np.asarray(t, dtype=float) / duration, 0.0, 1.0)
    edges = np.asarray(tr.edges, dtype=float)
    k = np.clip(np.searchsorted(edges, s, side="right") - 1, 0, n - 1)
    loc = (s - edges[k]) / (edges[k + 1] - edges[k])  # the mesh may be graded
    basis = lagrange_basis(tr.tau, loc)  # (len(t), d + 1)
    rows = _state_rows(tr)[:, 0:2]  # (3N+1, 2)
    nodes = w[rows] * pb.Q_SCALE[0:2].reshape((1, 2) + (1,) * (w.ndim - 1))
    pts = nodes[k[:, None] * d + np.arange(d + 1)[None, :]]  # (len(t), d + 1, 2, ...)
    return np.einsum("tr,tr...->t...", basis, pts)


def angles_at(solver: OcpSolver, sol: OcpSolution, duration: float, t: np.ndarray) -> np.ndarray:
    """θ(t) of a solution at any times (s), (len(t), 2): its transcription's interpolant."""
    return _angles(solver.tr, np.asarray(sol._w, dtype=float), duration, t)


def weight_derivative(
    solver: OcpSolver,
    sol: OcpSolution,
    subject: Subject,
    theta0: np.ndarray,
    duration: float,
    end_point: tuple[float, float] | None,
) -> np.ndarray:
    """dw/dα (n_w, 8) of ``sol``, the solution ``solver`` found for this OCP."""
    tr = solver.tr
    weights = np.asarray(sol.weights, dtype=float)
    p = pb.parameter_vector(weights, subject, duration, end_point)
    x_start = pb.equilibrium_state(subject, np.asarray(theta0, dtype=float))
    if solver.shooting:
        p, (lbx, ubx) = tr.nlp_parameters(p, x_start), tr.bounds()
    else:
        lbx, ubx = tr.bounds(x_start)
    w, lam_g = np.asarray(sol._w, dtype=float), np.asarray(sol._lam_g, dtype=float)
    hess_fn, jac_fn, grad_fn = _functions(solver)
    triu = _scipy(hess_fn(w, p, 1.0, lam_g))
    hess = (triu + triu.T - sp.diags(triu.diagonal())).tocsc()
    jac_g = _scipy(jac_fn(w, p)[1])

    # ∇f = s Σ αi ∇Ti + ∇(regulariser), linear in α at fixed s = p[inv_scale]: its derivatives
    # are exact differences of ∇f at unit weight vectors (one batched call).
    lay = pb.LAYOUT
    s = p[lay.inv_scale]
    cols = np.column_stack([np.zeros(N_COSTS), np.eye(N_COSTS), weights])  # (8, 10)
    ps = np.repeat(p[:, None], cols.shape[1], axis=1)
    ps[lay.weights] = cols
    grads = np.asarray(_grad_map(solver, grad_fn)(w, ps)[1])  # (n_w, 10)
    g_zero = grads[:, 0]
    d_alpha = grads[:, 1 : 1 + N_COSTS] - g_zero[:, None]
    d_scale = (grads[:, -1] - g_zero) / s
    # total derivative along α, with s = 1/Σ αi typ_i moving too
    rhs_w = -(d_alpha + np.outer(d_scale, -(s**2) * TYPICAL_COST))  # (n_w, 8)

    # Bounds: IPOPT's solution is that of its barrier problem at the final μ (~1e-9): no
    # variable sits exactly on a bound, distance × multiplier ≈ μ.  μ's bang arcs at the ends
    # sit 1e-6 to 4e-5 from |μ| = 5000 with multipliers 1e-3 to 3e-5, some weakly active
    # (distance ≈ multiplier).  An active set (a distance test ≤ 1e-7) called them all free
    # and made dw/dα wrong by an order of magnitude (hand jerk); the derivative of the barrier
    # solution itself is smooth and exact: the bounds enter as the primal-dual diagonal
    # Σ = |λx| / distance (IPOPT's own, as in sIPOPT), which pins strongly active variables
    # (Σ ~ 1e3) and leaves inactive ones free (Σ ~ 1e-4).  Only fixed variables are removed.
    lam_x = np.asarray(sol._lam_x, dtype=float)
    fixed = lbx == ubx
    with np.errstate(invalid="ignore", divide="ignore"):
        dist = np.where(lam_x < 0, w - lbx, ubx - w)
        sigma = np.where(
            np.isfinite(dist) & (lam_x != 0), np.abs(lam_x) / np.maximum(dist, 1e-14), 0.0
        )
    free = np.flatnonzero(~fixed)
    hess = hess + sp.diags(sigma)  # the fixed rows and columns are dropped below
    eq = tr.lbg == tr.ubg
    active = eq | (np.abs(lam_g) > 1e-8)
    rows = np.flatnonzero(active)
    h_ff = hess[free][:, free]
    j_af = jac_g[rows][:, free]
    kkt = sp.bmat([[h_ff, j_af.T], [j_af, None]], format="csc")
    rhs = np.vstack([rhs_w[free], np.zeros((len(rows), N_COSTS))])
    try:
        sol_kkt = spla.splu(kkt).solve(rhs)
    except RuntimeError:  # singular (redundant active rows): least squares
        sol_kkt = np.linalg.lstsq(kkt.toarray(), rhs, rcond=None)[0]
    dw = np.zeros((tr.n_w, N_COSTS))
    dw[free] = sol_kkt[: len(free)]
    return dw


def _grad_map(solver: OcpSolver, grad_fn: ca.Function) -> ca.Function:
    """``grad_fn`` at the 10 parameter vectors of ``weight_derivative`` in one call (built once
    per solver)."""
    if "_grad_map" not in solver.__dict__:
        solver.__dict__["_grad_map"] = grad_fn.map(N_COSTS + 2)
    return solver.__dict__["_grad_map"]


def path_jacobian(
    solver: OcpSolver,
    sol: OcpSolution,
    subject: Subject,
    theta0: np.ndarray,
    duration: float,
    end_point: tuple[float, float] | None,
    n: int = 200,
    times: np.ndarray | None = None,
) -> np.ndarray:
    """d hand(t_k) / d α, shape (n, 2, 8), on n equally spaced times over [0, T] (or at
    ``times``, s), of the solution ``sol`` that ``solver`` found for this subject, start,
    duration and end point."""
    tr = solver.tr
    w = np.asarray(sol._w, dtype=float)
    dw = weight_derivative(solver, sol, subject, theta0, duration, end_point)
    t = np.linspace(0.0, duration, n) if times is None else np.asarray(times, dtype=float)
    theta = _angles(tr, w, duration, t)
    jk = fingertip_jacobian(subject, theta[:, 0], theta[:, 1])  # (n, 2, 2)
    dtheta = _angles(tr, dw, duration, t)  # (n, 2, 8)
    return np.einsum("kab,kbi->kai", jk, dtheta)
