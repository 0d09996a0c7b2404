"""Optimality certificate of a collocation or shooting solution (Text S1 §2.1).

The costates are read from the multipliers λ of the collocation equations.  With the equation at
collocation point j of interval k written as ``(Σr C[r,j] Z̃r)/h − f(Z, U)/S = 0`` (S the state
scales) and the objective ``σ Σ h Bj L(Zj, Uj)``, stationarity in Uj reads
``σ h Bj ∂L/∂u − Σi λi/Si ∂fi/∂u = 0``, i.e. ``∂L/∂u + p·∂f/∂u = 0`` with
``p = −λ / (S σ h Bj)``: the discrete image of the PMP's ``∂H/∂u = 0``.  Two conditions that the
KKT system does *not* impose exactly, and so test the solution and this reading of the
multipliers:

- the Hamiltonian ``H = p·f + L`` is constant along the trajectory (autonomous, fixed T);
- transversality on the bar: ``p(T)`` (at the last collocation point, which is t = T) is in the
  span of the gradients of the terminal manifold m(q), i.e. orthogonal to its tangent space.

Shooting (reachlab.ocp.shooting): with the gap ``x̃_{k+1} − F̃(x̃_k, u_k) = 0`` of stage k and
the start row ``x̃_0 − x̃_s = 0``, stationarity in x̃_{k+1} is the discrete adjoint recursion
``p̃_k = ∂F̃ᵀ p̃_{k+1} + σ ∂Φ_k`` with ``p̃ = −λ/σ``: the costate at t_{k+1} is
``p = −λ_gap,k / (S σ)`` (at t_0 from the start row's λ), paired with the stage's μ.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from reachlab.ocp import problem as pb

if TYPE_CHECKING:
    from reachlab.ocp.collocation import Transcription
    from reachlab.ocp.shooting import Shooting


def costates(tr: Transcription, lam_g: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Unscaled costates at the collocation points, (N, d, 8)."""
    lay = pb.LAYOUT
    h = (p[lay.duration] * tr.mesh).reshape(-1, 1, 1)
    sigma = p[lay.inv_scale]
    lam = lam_g[tr.g_coll]  # (N, d, 8)
    quad = tr.B[1:].reshape(1, -1, 1)
    return -lam / (pb.Q_SCALE.reshape(1, 1, -1) * sigma * h * quad)


def shooting_costates(tr: Shooting, lam_g: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Unscaled costates of (q, μ) at the nodes t_0 … t_N, (N+1, 10); μ(0) is free, so its
    costate there is 0."""
    start = np.zeros(tr.x_scale.size)
    start[: tr.g_start.size] = lam_g[tr.g_start]
    lam = np.vstack([start, lam_g[tr.g_gap]])
    return -lam / (tr.x_scale.reshape(1, -1) * p[pb.LAYOUT.inv_scale])


def certificate(
    tr: Transcription | Shooting,
    w: np.ndarray,
    lam_g: np.ndarray,
    p: np.ndarray,
    g_value: np.ndarray,
    lbx: np.ndarray,
    ubx: np.ndarray,
) -> dict:
    if hasattr(tr, "g_gap"):  # shooting: H at the nodes, each with its stage's μ
        costate = shooting_costates(tr, lam_g, p)
        x = w[tr._rows_x]
        u = w[tr._rows_u]
        f, lagr = tr.lagrangian_fn(x[1:].T, u.T, p)
        f0, lagr0 = tr.lagrangian_fn(np.repeat(x[:1].T, tr.stages, 1), u.T, p)
        f = np.hstack([np.asarray(f0)[:, :1], np.asarray(f)])
        lagr = np.concatenate([np.asarray(lagr0).ravel()[:1], np.asarray(lagr).ravel()])
        times, q_end, p_end = tr.edges, x[-1, : pb.N_STATES], costate[-1, : pb.N_STATES]
    else:
        n, d = tr.nodes, tr.C.shape[0] - 1
        costate = costates(tr, lam_g, p)
        q_nodes = tr.states(w) / pb.Q_SCALE
        u = tr.controls(w) / pb.U_SCALE
        s = tr.slack_values(w)
        q_coll = np.array([q_nodes[k * d + j] for k in range(n) for j in range(1, d + 1)])
        sl = np.zeros((n * d, 2)) if s is None else s.reshape(-1, 2) / pb.POWER_SCALE
        f, lagr = tr.lagrangian_map(q_coll.T, u.reshape(-1, 2).T, sl.T, p)
        times, q_end, p_end = tr.collocation_times(1.0).ravel(), q_nodes[-1], costate[-1, -1]
    pf = costate.reshape(-1, costate.shape[-1]) * np.asarray(f).T
    lagr = np.asarray(lagr).ravel()
    ham = pf.sum(axis=1) + lagr
    size = np.abs(pf).sum(axis=1) + np.abs(lagr)  # magnitude of H's terms: its scale
    scale = float(size.max())
    viol_g = np.maximum(tr.lbg - g_value, 0.0) + np.maximum(g_value - tr.ubg, 0.0)
    viol_x = np.maximum(lbx - w, 0.0) + np.maximum(w - ubx, 0.0)
    out = {
        "constraint_violation": float(max(viol_g.max(initial=0.0), viol_x.max(initial=0.0))),
        "hamiltonian_mean": float(np.mean(ham)),
        "hamiltonian_variation": float(np.max(ham) - np.min(ham)),
        "hamiltonian_relative_variation": float((np.max(ham) - np.min(ham)) / max(scale, 1e-12)),
        "hamiltonian_interior_relative_variation": _interior_variation(ham, times, scale),
        "transversality_residual": None,
    }
    if tr.manifold.tangent_dim == 1:  # the tangent space is a line: transversality a test
        out["transversality_residual"] = transversality_residual(tr, q_end, p_end, p)
        out["costate_end"] = np.asarray(p_end).tolist()
    return out


def transversality_residual(
    tr: Transcription | Shooting, q_end_scaled: np.ndarray, p_end: np.ndarray, p: np.ndarray
) -> float:
    """|cos| between the costate p(T) and the tangent space of the bar manifold at q(T).

    The tangent space is one-dimensional (7 conditions in R^8): the null space of ∂m/∂q.
    Measured in the NLP's scaled coordinates (p̃ = p S, t̃ = t / S), where all components are
    O(1): 0 for exact transversality, about 1/sqrt(8) for an unrelated vector.
    """
    jac = np.asarray(tr.manifold_fn(q_end_scaled, p))  # (7, 8), in unscaled q
    _, _, vt = np.linalg.svd(jac * pb.Q_SCALE.reshape(1, -1))
    tangent = vt[-1]
    ps = np.asarray(p_end) * pb.Q_SCALE
    return float(abs(ps @ tangent) / max(np.linalg.norm(ps) * np.linalg.norm(tangent), 1e-300))


def _interior_variation(ham: np.ndarray, s: np.ndarray, scale: float) -> float:
    """Variation of H over 0.1 T ≤ t ≤ 0.9 T, i.e. away from the short bang arcs of μ at the
    ends (``s`` the collocation times over T)."""
    inner = ham[(s >= 0.1) & (s <= 0.9)]
    return float((inner.max() - inner.min()) / max(scale, 1e-12))
