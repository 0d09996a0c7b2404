"""Every model solved for every participant and posture, measured as the paper measures its
recordings (onset and offset at 5 % of the peak fingertip speed), and the geodesic model as
Text S1 states it (the geodesic path on a minimum-jerk time course)."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from reachlab import arm
from reachlab.costs import MODELS
from reachlab.errors import ParameterError
from reachlab.features import min_jerk, path_features, signed_chord_distance
from reachlab.ocp import OcpSolution, get_solver
from reachlab.paper.population import POSTURES, Participant

FEATURES = (
    "rp", "mv_deg", "sipc", "joint_coupling_r2", "tpv", "vpeak_vmean", "cd",
    "shoulder_amplitude_deg", "elbow_amplitude_deg", "concave_lobe", "convex_lobe",
    "tpv_5pct", "vpeak_vmean_5pct",
)  # fmt: skip
ONSET = 0.05  # the paper's onset/offset: fingertip speed at 5 % of its peak (Motion analysis)


def geodesic_minimum_jerk(solution: OcpSolution, subject: arm.Subject, n: int = 200) -> dict:
    """The geodesic model as Text S1 §2.2.2 states it: the OCP's geodesic path, travelled with
    a minimum-jerk time course of the fingertip's arc length (10s³ − 15s⁴ + 6s⁵).

    The geodesic cost ∫ (θ̇ᵀMθ̇)^½ dt does not depend on how the path is timed, so the OCP's
    time course is whatever its constraints and regulariser leave; the path is the geodesic.
    Returns t, hand, theta, speed (n samples) and the path features of the retimed movement.
    """
    hand, theta = np.asarray(solution.hand), np.asarray(solution.theta)
    seg = np.linalg.norm(np.diff(hand, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    keep = np.concatenate([[True], seg > 0])
    T = float(solution.t[-1] - solution.t[0])
    tau = np.linspace(0.0, 1.0, n)
    s_new = s[-1] * min_jerk(tau)
    hand_new = np.column_stack([np.interp(s_new, s[keep], c[keep]) for c in hand.T])
    theta_new = np.column_stack([np.interp(s_new, s[keep], c[keep]) for c in theta.T])
    speed = s[-1] * (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / T  # d/dt of s(t), exact
    t = tau * T
    feats = path_features(t, hand_new, subject.L, theta=theta_new, speed=speed, bar_x=subject.bar_x)
    return {"t": t, "hand": hand_new, "theta": theta_new, "speed": speed, "features": feats}


def lobes(hand: np.ndarray) -> tuple[float, float]:
    """The largest deviation above (concave) and below (convex) the chord, over its length:
    sIPC is the larger of the two with its sign, so an S-shaped path's sIPC flips sign when
    one lobe outgrows the other."""
    hand = np.asarray(hand, dtype=float)
    d = signed_chord_distance(hand) / max(float(np.linalg.norm(hand[-1] - hand[0])), 1e-12)
    return float(max(d.max(), 0.0)), float(max(-d.min(), 0.0))


def _row(
    features: dict[str, Any], t: np.ndarray, hand: np.ndarray, speed: np.ndarray, L: float
) -> dict[str, float | None]:
    """A movement's features; ``*_5pct`` between onset and offset at 5 % of peak speed, as the
    paper treated its simulations ('treated using the methods described in ... Motion
    Analysis') and its recordings (Table 2)."""
    row = {k: features.get(k) for k in FEATURES}
    row["concave_lobe"], row["convex_lobe"] = lobes(hand)
    moving = np.flatnonzero(speed >= ONSET * speed.max())
    window = slice(int(moving[0]), int(moving[-1]) + 1)
    trimmed = path_features(t[window], hand[window], L, speed=speed[window])
    row["tpv_5pct"], row["vpeak_vmean_5pct"] = trimmed.tpv, trimmed.vpeak_vmean
    return row


def _fingertip_speed(sol: OcpSolution, subject: arm.Subject) -> np.ndarray:
    jac = arm.fingertip_jacobian(subject, sol.theta[:, 0], sol.theta[:, 1])
    return np.linalg.norm(np.einsum("tij,tj->ti", jac, sol.dtheta), axis=1)


def simulate_population(
    people: Sequence[Participant],
    *,
    models: Sequence[str] | None = None,
    postures: Sequence[str] = POSTURES,
    nodes: int | None = None,
    energy: str = "smooth",
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Every model from every posture of every participant: per model, posture and
    participant the features of the optimal movement (None where the solve did not converge).

    Each solve starts cold (the solver's deterministic strategy), as the nominal ``simulate``
    does: a warm start from a neighbour's optimum could pick another local optimum of the
    non-convex absolute work. The geodesic is also given Text S1's minimum-jerk time course
    (``geodesic_mj``, same path).
    """
    models = list(MODELS) if models is None else list(models)
    unknown = [m for m in models if m not in MODELS]
    if unknown:
        raise ParameterError(f"unknown model(s) {unknown}; expected some of {list(MODELS)}")
    bad = [p for p in postures if p not in arm.POSTURES]
    if bad:
        raise ParameterError(f"unknown posture(s) {bad}; expected some of {list(POSTURES)}")
    solver = get_solver("bar", nodes, energy)
    out: dict[str, dict[str, list]] = {m: {p: [] for p in postures} for m in models}
    if "geodesic" in models:
        out["geodesic_mj"] = {p: [] for p in postures}
    failures: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    for model in models:
        for posture in postures:
            for person in people:
                sol = solver.solve(
                    MODELS[model],
                    person.subject,
                    person.theta0[posture],
                    person.duration[posture],
                )
                ok = bool(sol.converged)
                out[model][posture].append(
                    _row(
                        sol.features.to_dict(),
                        sol.t,
                        sol.hand,
                        _fingertip_speed(sol, person.subject),
                        person.subject.L,
                    )
                    if ok
                    else None
                )
                if not ok:
                    failures.append(
                        {
                            "model": model,
                            "posture": posture,
                            "participant": person.index,
                            "status": sol.status,
                        }
                    )
                if model == "geodesic":
                    mj = geodesic_minimum_jerk(sol, person.subject)
                    out["geodesic_mj"][posture].append(
                        _row(
                            mj["features"].to_dict(),
                            mj["t"],
                            mj["hand"],
                            mj["speed"],
                            person.subject.L,
                        )
                        if ok
                        else None
                    )
            if progress is not None:
                progress(f"{model} from {posture}: {time.perf_counter() - t0:.0f} s")
    return {"features": out, "not_converged": failures, "seconds": time.perf_counter() - t0}
