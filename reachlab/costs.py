"""The eight costs of Berret et al. 2011 (science.md §5, misprints corrected) and their mixes.

Each cost is the integral over [0, T] of an integrand of the state
``q = (θ1, θ2, θ̇1, θ̇2, τ1, τ2, τ̇1, τ̇2)`` and control ``u = μ``.  Higher derivatives come from
the dynamics: ``θ⃛ = ∂θ̈/∂q · q̇`` (θ̈ is a function of the state), so jerks need no extra states.
The integrands are written once, on CasADi SX symbols, and used both by the NLP and to evaluate
every Ci on a solution.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import casadi as ca
import numpy as np

from reachlab import arm
from reachlab.errors import ParameterError

COST_NAMES = (
    "hand_jerk",
    "angle_jerk",
    "angle_acceleration",
    "torque_change",
    "torque",
    "geodesic",
    "energy",
    "effort",
)
N_COSTS = len(COST_NAMES)
ENERGY = COST_NAMES.index("energy")
GEODESIC = COST_NAMES.index("geodesic")


def _unit(name: str) -> np.ndarray:
    w = np.zeros(N_COSTS)
    w[COST_NAMES.index(name)] = 1.0
    return w


MODELS: dict[str, np.ndarray] = {name: _unit(name) for name in COST_NAMES}
# The paper's hybrid model, 0.1 C3 + C7 in SI units (energy : angle acceleration ≈ 10 : 1).
MODELS["hybrid"] = 0.1 * _unit("angle_acceleration") + _unit("energy")

# The paper's search re-scaling vector r (science.md §5), in COST_NAMES order.
PAPER_RESCALING = np.array([1e2, 1e1, 1e3, 1e2, 1e4, 1e5, 1e4, 1.0])

# Typical magnitude of each Ci for a 0.7 s reach of the mean participant (measured on the
# single-cost optima from the five postures, rounded).  Only used to scale the NLP objective to
# O(1); it does not change any optimum.
TYPICAL_COST = np.array([5e2, 5e3, 5e1, 5e2, 2e2, 1.0, 1.0, 5e4])

# Paper's smoothing of |z|: tanh(10 z) z (z a joint power in W).
TANH_GAIN = 10.0
# The geodesic integrand sqrt(θ̇ᵀMθ̇) has an infinite slope at rest; sqrt(v + ε²) − ε is smooth,
# zero at rest and differs from the exact value by less than ε (units of sqrt(kg m²)/s).
GEODESIC_EPS = 1e-2


def weights_vector(
    model: str | None = None,
    weights: Mapping[str, float] | Sequence[float] | np.ndarray | None = None,
) -> np.ndarray:
    """The weight vector α (8,) of a named model, or of explicit weights, or both.

    With both, ``weights`` (a mapping) overrides the model's entries.  Weights must be finite and
    non-negative, and not all zero.
    """
    if model is None and weights is None:
        raise ParameterError("give a model name or weights")
    if model is not None:
        key = model.strip().lower()
        if key not in MODELS:
            raise ParameterError(f"unknown model {model!r}; expected one of {', '.join(MODELS)}")
        alpha = MODELS[key].copy()
    else:
        alpha = np.zeros(N_COSTS)
    if weights is not None:
        if isinstance(weights, Mapping):
            for name, value in weights.items():
                key = str(name).strip().lower()
                if key not in COST_NAMES:
                    raise ParameterError(
                        f"unknown cost {name!r}; expected one of {', '.join(COST_NAMES)}"
                    )
                alpha[COST_NAMES.index(key)] = _finite(value, key)
        else:
            values = np.asarray(weights, dtype=float).ravel()
            if values.shape != (N_COSTS,):
                raise ParameterError(f"a weight vector has {N_COSTS} entries, got {values.size}")
            alpha = np.array([_finite(v, n) for v, n in zip(values, COST_NAMES, strict=True)])
    if np.any(alpha < 0):
        raise ParameterError("weights must be non-negative")
    if not np.any(alpha > 0):
        raise ParameterError("at least one weight must be positive")
    return alpha


def _finite(value: Any, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"weight of {name} is not a number: {value!r}") from None
    if not np.isfinite(v):
        raise ParameterError(f"weight of {name} is not finite: {v}")
    return v


def dynamics(p: arm.ArmParams, q: Any, u: Any) -> Any:
    """q̇ = f(q, u) of the arm with actuator dynamics τ̈ = μ (science.md §3)."""
    ddth = arm.forward_dynamics(p, q[0], q[1], q[2], q[3], q[4], q[5])
    return ca.vertcat(q[2], q[3], ddth[0], ddth[1], q[6], q[7], u[0], u[1])


def joint_powers(q: Any) -> Any:
    """The two joint powers θ̇i τi (W) of a state q: CasADi in, CasADi out; a NumPy state gives
    a NumPy (2,) array."""
    if isinstance(q, np.ndarray):
        return np.array([q[2] * q[4], q[3] * q[5]])
    return ca.vertcat(q[2] * q[4], q[3] * q[5])


def integrands(
    p: arm.ArmParams,
    q: ca.SX,
    u: ca.SX,
    energy: str = "smooth",
    gain: Any = TANH_GAIN,
    *,
    accel: ca.SX | None = None,
    jerk: ca.SX | None = None,
) -> list[ca.SX]:
    """The eight integrands (SX) in COST_NAMES order.

    ``energy``: "smooth" gives the paper's Σ tanh(k zi) zi (k = ``gain``, 10 in the paper),
    "exact" gives Σ |zi|, "none" gives zero (the transcription then supplies the term itself,
    e.g. with power slacks).  ``accel`` (θ̈) and ``jerk`` (θ⃛) may be given, e.g. as NLP
    variables of an implicit-dynamics transcription; otherwise they follow from the forward
    dynamics, θ⃛ = ∂θ̈/∂q · q̇ (θ̈ depends on (θ, θ̇, τ) only, so θ⃛ needs no control).
    """
    if accel is not None and jerk is not None:
        return _terms(p, q, u, accel, jerk, energy, gain)
    # differentiate with respect to fresh symbols, then substitute the (possibly scaled) inputs
    q0, u0 = ca.SX.sym("q", 8), ca.SX.sym("u", 2)
    f = dynamics(p, q0, u0)
    ddth = f[2:4]
    out = _terms(p, q0, u0, ddth, ca.jtimes(ddth, q0, f), energy, gain)
    return ca.vertsplit(ca.substitute(ca.vertcat(*out), ca.vertcat(q0, u0), ca.vertcat(q, u)))


def _terms(p, q, u, ddth, jerk, energy: str, gain: Any) -> list[ca.SX]:
    th, dth = q[0:2], q[2:4]
    # Fingertip jerk in closed form: with φ1 = θ1, φ2 = θ1 + θ2 the fingertip is
    # Σ lk e^{iφk}, whose third derivative is Σ lk e^{iφk} (−3 φ̇k φ̈k + i (φ⃛k − φ̇k³)).  It re-uses
    # θ̈ and θ⃛ (far cheaper in the NLP's Hessian than differentiating the kinematics thrice).
    hand_jerk = ca.SX.zeros(2)
    for length, phi, dphi, ddphi, dddphi in (
        (p.l1, th[0], dth[0], ddth[0], jerk[0]),
        (p.l2, th[0] + th[1], dth[0] + dth[1], ddth[0] + ddth[1], jerk[0] + jerk[1]),
    ):
        radial, tangential = -3 * dphi * ddphi, dddphi - dphi**3
        c, s = ca.cos(phi), ca.sin(phi)
        hand_jerk += length * ca.vertcat(radial * c - tangential * s, radial * s + tangential * c)
    m11, m12, m22 = arm.mass_matrix(p, th[1])
    kinetic2 = m11 * dth[0] ** 2 + 2 * m12 * dth[0] * dth[1] + m22 * dth[1] ** 2
    z = joint_powers(q)
    if energy == "smooth":
        c7 = ca.sum1(ca.tanh(gain * z) * z)
    elif energy == "exact":
        c7 = ca.sum1(ca.fabs(z))
    elif energy == "none":
        c7 = ca.SX(0)
    else:
        raise ParameterError(f"energy mode must be 'smooth' or 'exact', not {energy!r}")
    return [
        ca.sumsqr(hand_jerk),
        ca.sumsqr(jerk),
        ca.sumsqr(ddth),
        ca.sumsqr(q[6:8]),
        ca.sumsqr(q[4:6]),
        ca.sqrt(kinetic2 + GEODESIC_EPS**2) - GEODESIC_EPS,
        c7,
        ca.sumsqr(u),
    ]
