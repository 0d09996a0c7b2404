"""The eight costs of Berret et al. 2011 (science.md §5, misprints corrected) and their mixes.

Each cost is the integral over [0, T] of an integrand of the state
``q = (θ1, θ2, θ̇1, θ̇2, τ1, τ2, τ̇1, τ̇2)`` and control ``u = μ``.  Higher derivatives come from
the dynamics: ``θ⃛ = ∂θ̈/∂q · q̇`` (θ̈ is a function of the state), so jerks need no extra states.
The integrands are written once, on CasADi SX symbols, and used both by the NLP and to evaluate
every Ci on a solution.  Each cost is declared as a residual and an activation (``COSTS``,
Crocoddyl's shape, the same as the user terms of reachlab.ocp.terms): e.g. hand jerk is the
fingertip jerk with a square activation, the absolute work the joint powers with an |·|
activation whose realisation (smooth tanh, exact, or slacks) the transcription chooses.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from reachlab import arm
from reachlab.errors import ParameterError
from reachlab.modes import Energy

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


@dataclass(frozen=True)
class Point:
    """Symbols at one point of the trajectory, unscaled SI units: what a cost's residual sees."""

    q: Any  # (8,) state
    prm: arm.ArmParams
    u: Any = None  # (2,) control μ
    accel: Any = None  # (2,) θ̈
    jerk: Any = None  # (2,) θ⃛

    @property
    def hand(self) -> Any:
        """Fingertip (x, y)."""
        return ca.vertcat(*arm.fingertip(self.prm, self.q[0], self.q[1]))


def _abs(r: Any, realisation: str = "smooth", gain: Any = TANH_GAIN) -> Any:
    """Σ|ri|: "smooth" is the paper's Σ tanh(k ri) ri, "exact" the kink itself.  A
    transcription may also realise it with slacks (s ≥ ±r, Σ s), then it does not call this."""
    if Energy.of(realisation) is Energy.SMOOTH:
        return ca.sum1(ca.tanh(gain * r) * r)
    return ca.sum1(ca.fabs(r))


# activation a(r) of a residual r; the "abs" one has realisations (see _abs)
ACTIVATIONS: dict[str, Callable[..., Any]] = {
    "square": lambda r, *_: ca.sumsqr(r),  # ‖r‖²
    "identity": lambda r, *_: ca.sum1(r),  # Σ r (r must be bounded below)
    "abs": _abs,
    # sqrt(r + ε²) − ε: √r smoothed at 0 (zero at rest, within ε of √r)
    "sqrt_eps": lambda r, *_: ca.sqrt(r + GEODESIC_EPS**2) - GEODESIC_EPS,
}


@dataclass(frozen=True)
class Cost:
    """One of the eight costs: its integrand is ``activation(residual(point))``."""

    name: str
    residual: Callable[[Point], Any]
    activation: str

    def value(self, pt: Point, realisation: str = "smooth", gain: Any = TANH_GAIN) -> Any:
        return ACTIVATIONS[self.activation](self.residual(pt), realisation, gain)


def _hand_jerk(pt: Point) -> Any:
    # Fingertip jerk in closed form: with φ1 = θ1, φ2 = θ1 + θ2 the fingertip is
    # Σ lk e^{iφk}, whose third derivative is Σ lk e^{iφk} (−3 φ̇k φ̈k + i (φ⃛k − φ̇k³)).  It re-uses
    # θ̈ and θ⃛ (far cheaper in the NLP's Hessian than differentiating the kinematics thrice).
    p, th, dth, ddth, jerk = pt.prm, pt.q[0:2], pt.q[2:4], pt.accel, pt.jerk
    hand_jerk = ca.SX.zeros(2)
    for length, phi, dphi, ddphi, dddphi in (
        (p.l1, th[0], dth[0], ddth[0], jerk[0]),
        (p.l2, th[0] + th[1], dth[0] + dth[1], ddth[0] + ddth[1], jerk[0] + jerk[1]),
    ):
        radial, tangential = -3 * dphi * ddphi, dddphi - dphi**3
        c, s = ca.cos(phi), ca.sin(phi)
        hand_jerk += length * ca.vertcat(radial * c - tangential * s, radial * s + tangential * c)
    return hand_jerk


def _kinetic2(pt: Point) -> Any:
    """θ̇ᵀ M θ̇ (twice the kinetic energy): the geodesic cost is its square root."""
    dth = pt.q[2:4]
    m11, m12, m22 = arm.mass_matrix(pt.prm, pt.q[1])
    return m11 * dth[0] ** 2 + 2 * m12 * dth[0] * dth[1] + m22 * dth[1] ** 2


# The eight costs as residual + activation (Crocoddyl's shape), in COST_NAMES order.
COSTS: tuple[Cost, ...] = (
    Cost("hand_jerk", _hand_jerk, "square"),
    Cost("angle_jerk", lambda pt: pt.jerk, "square"),
    Cost("angle_acceleration", lambda pt: pt.accel, "square"),
    Cost("torque_change", lambda pt: pt.q[6:8], "square"),
    Cost("torque", lambda pt: pt.q[4:6], "square"),
    Cost("geodesic", _kinetic2, "sqrt_eps"),
    Cost("energy", lambda pt: joint_powers(pt.q), "abs"),  # the joint powers θ̇i τi
    Cost("effort", lambda pt: pt.u, "square"),
)
assert tuple(c.name for c in COSTS) == COST_NAMES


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

    ``energy``: the realisation of the absolute work's |·| activation, "smooth" (the paper's
    Σ tanh(k zi) zi, k = ``gain``, 10 in the paper) or "exact" (Σ |zi|).  ``accel`` (θ̈) and
    ``jerk`` (θ⃛) may be given, e.g. as NLP variables of an implicit-dynamics transcription;
    otherwise they follow from the forward dynamics, θ⃛ = ∂θ̈/∂q · q̇ (θ̈ depends on (θ, θ̇, τ)
    only, so θ⃛ needs no control).
    """
    if accel is not None and jerk is not None:
        pt = Point(q=q, prm=p, u=u, accel=accel, jerk=jerk)
        return [c.value(pt, energy, gain) for c in COSTS]
    # differentiate with respect to fresh symbols, then substitute the (possibly scaled) inputs
    q0, u0 = ca.SX.sym("q", 8), ca.SX.sym("u", 2)
    f = dynamics(p, q0, u0)
    ddth = f[2:4]
    pt = Point(q=q0, prm=p, u=u0, accel=ddth, jerk=ca.jtimes(ddth, q0, f))
    out = [c.value(pt, energy, gain) for c in COSTS]
    return ca.vertsplit(ca.substitute(ca.vertcat(*out), ca.vertcat(q0, u0), ca.vertcat(q, u)))
