"""The continuous optimal control problem, independent of its transcription.

Minimise ``∫₀ᵀ Σ αi ci(q, u) dt`` subject to ``q̇ = f(q, u)`` (reachlab.costs.dynamics), the
bounds of Text S1 Eq. 3, an equilibrium start at θ0 and an equilibrium end on the target
manifold: the bar ``x(T) = 0.85 L`` (free height) or a given fingertip point.

Everything that varies between solves (weights, the subject's inertial parameters, duration,
target point, objective scale) is a vector of NLP parameters; the start state enters as fixed
variable bounds.  Neither needs a rebuild.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from reachlab import arm
from reachlab.costs import N_COSTS, TANH_GAIN, TYPICAL_COST
from reachlab.errors import ParameterError
from reachlab.modes import Target

N_STATES = 8
N_CONTROLS = 2
STATE_NAMES = ("theta1", "theta2", "dtheta1", "dtheta2", "tau1", "tau2", "dtau1", "dtau2")

# Variable scales (typical magnitudes): the NLP works on q / Q_SCALE, u / U_SCALE so that IPOPT
# sees O(1) variables; the collocation equations are divided by the same scales.
Q_SCALE = np.array([1.0, 1.0, 5.0, 5.0, 10.0, 10.0, 100.0, 100.0])
U_SCALE = np.array([1000.0, 1000.0])
POWER_SCALE = 5.0  # W, for the absolute-work slacks
A_SCALE = 20.0  # rad/s², joint accelerations (implicit-dynamics variables)
J_SCALE = 300.0  # rad/s³, joint jerks
RESIDUAL_SCALE = np.array([1.0, 1.0, 10.0, 10.0])  # N·m, N·m/s: inverse dynamics and its rate

Q_LOWER = np.array(
    [
        arm.BOUNDS["theta1"][0],
        arm.BOUNDS["theta2"][0],
        *(2 * [arm.BOUNDS["dtheta"][0]]),
        *(2 * [arm.BOUNDS["tau"][0]]),
        *(2 * [arm.BOUNDS["dtau"][0]]),
    ]
)
Q_UPPER = np.array(
    [
        arm.BOUNDS["theta1"][1],
        arm.BOUNDS["theta2"][1],
        *(2 * [arm.BOUNDS["dtheta"][1]]),
        *(2 * [arm.BOUNDS["tau"][1]]),
        *(2 * [arm.BOUNDS["dtau"][1]]),
    ]
)
U_LOWER = np.full(2, arm.BOUNDS["mu"][0])
U_UPPER = np.full(2, arm.BOUNDS["mu"][1])

# A vanishing regulariser ρ ∫ Σ(μ/1000)² dt / T on the (normalised) objective: the smoothness
# costs do not contain μ at all (a singular problem); this makes the control unique without
# moving the optimum measurably (its share of the objective is ~1e-7).
CONTROL_REGULARISER = 1e-6

_NA = arm.N_ARM_PARAMS


class ParamLayout:
    """Slices of the NLP parameter vector p."""

    weights: slice = slice(0, N_COSTS)
    arm: slice = slice(N_COSTS, N_COSTS + _NA)
    duration: int = N_COSTS + _NA
    target: slice = slice(N_COSTS + _NA + 1, N_COSTS + _NA + 3)
    inv_scale: int = N_COSTS + _NA + 3
    gain: int = N_COSTS + _NA + 4  # k of the tanh(k z) z smoothing
    size: int = N_COSTS + _NA + 5


LAYOUT = ParamLayout()


def objective_scale(weights: np.ndarray) -> float:
    """Σ αi · typical(Ci): dividing the objective by it makes the NLP objective O(1)."""
    return float(np.dot(weights, TYPICAL_COST))


def parameter_vector(
    weights: np.ndarray,
    subject: arm.Subject,
    duration: float,
    end_point: tuple[float, float] | None,
    gain: float = TANH_GAIN,
) -> np.ndarray:
    p = np.zeros(LAYOUT.size)
    p[LAYOUT.weights] = weights
    p[LAYOUT.arm] = subject.params_vector()
    p[LAYOUT.duration] = duration
    p[LAYOUT.target] = (0.0, 0.0) if end_point is None else end_point
    p[LAYOUT.inv_scale] = 1.0 / objective_scale(weights)
    p[LAYOUT.gain] = gain
    return p


def validated_inputs(
    manifold: TargetManifold, subject: arm.Subject, theta0, duration, end_point
) -> tuple[np.ndarray, float, tuple[float, float] | None]:
    """(θ0, T, end point) of one solve, checked (ParameterError otherwise); the end point is
    None unless the target needs one."""
    theta0 = np.asarray(theta0, dtype=float).ravel()
    if theta0.shape != (2,) or not np.all(np.isfinite(theta0)):
        raise ParameterError("theta0 must be two finite angles (rad)")
    if not (Q_LOWER[0] <= theta0[0] <= Q_UPPER[0]) or not (Q_LOWER[1] <= theta0[1] <= Q_UPPER[1]):
        raise ParameterError("theta0 is outside the joint bounds (Text S1 Eq. 3)")
    duration = float(duration)
    if not (math.isfinite(duration) and 0.1 <= duration <= 5.0):
        raise ParameterError(f"duration {duration} s is outside 0.1-5 s")
    if not manifold.needs_point:
        return theta0, duration, None
    if end_point is None:
        raise ParameterError("a point target needs end_point=(x, y)")
    end_point = (float(end_point[0]), float(end_point[1]))
    if math.hypot(*end_point) > subject.L * 0.999:
        raise ParameterError(f"end point {end_point} is out of the arm's reach")
    return theta0, duration, end_point


def implicit_residuals(prm: arm.ArmParams, q: ca.SX, acc: ca.SX, jrk: ca.SX) -> ca.SX:
    """(r, ṙ) with r = M(θ) a + C θ̇ + G + F θ̇ − τ (inverse dynamics) and ṙ its time
    derivative along (θ̇, a, τ̇) with ȧ = j: the dynamics in implicit form, with θ̈ = a and
    θ⃛ = j as variables (reachlab.ocp.collocation)."""
    th, dth, tau = ca.SX.sym("th", 2), ca.SX.sym("dth", 2), ca.SX.sym("tau", 2)
    a, j, dtau = ca.SX.sym("a", 2), ca.SX.sym("j", 2), ca.SX.sym("dtau", 2)
    r = ca.vertcat(*arm.inverse_dynamics(prm, th[0], th[1], dth[0], dth[1], a[0], a[1])) - tau
    x = ca.vertcat(th, dth, a, tau)
    rdot = ca.jtimes(r, x, ca.vertcat(dth, a, j, dtau))
    out = ca.vertcat(r, rdot)
    return ca.substitute(
        out,
        ca.vertcat(th, dth, tau, a, j, dtau),
        ca.vertcat(q[0:2], q[2:4], q[4:6], acc, jrk, q[6:8]),
    )


def equilibrium_state(subject: arm.Subject, theta: np.ndarray) -> np.ndarray:
    q = np.zeros(N_STATES)
    q[0:2] = theta
    q[4:6] = arm.equilibrium_torque(subject, theta)
    return q


class TargetManifold:
    """The end condition x(T) ∈ manifold (Text S1 Eq. 6), declared once; the transcription and
    the certificate ask it, instead of branching on the target's name.

    Every target ends at rest: θ̇(T) = 0 and τ̇(T) = 0 are bounds on the last state, and
    τ(T) = G(θ(T)) (equilibrium) is a row of ``rows``, with the target's own rows.
    """

    name: str = ""
    row_scale: np.ndarray  # scales of the rows of ``rows`` (the NLP sees O(1) residuals)
    needs_point: bool = False  # whether the end point p[LAYOUT.target] is an input
    # dimension of the tangent space of the full manifold; 1 makes transversality a test
    tangent_dim: int = 0

    def fingertip_rows(self, p: arm.ArmParams, hand: tuple, point: ca.SX) -> list:
        raise NotImplementedError

    def end_fingertip(self, subject: arm.Subject, theta0: np.ndarray, end_point) -> tuple:
        """The fingertip end of the default initial guess."""
        raise NotImplementedError

    def bar_x(self, subject: arm.Subject) -> float | None:
        """The bar's abscissa for the path features, if the target is the bar."""
        return None

    def rows(self, p: arm.ArmParams, q: ca.SX, point: ca.SX) -> ca.SX:
        """The rows of m(q) = 0 that are not simple bounds (unscaled)."""
        hand = arm.fingertip(p, q[0], q[1])
        g1, g2 = arm.gravity(p, q[0], q[1])
        return ca.vertcat(*self.fingertip_rows(p, hand, point), q[4] - g1, q[5] - g2)


class Bar(TargetManifold):
    """The vertical bar x(T) = 0.85 L at a free height (Text S1 Eq. 6)."""

    name = Target.BAR
    row_scale = np.array([0.1, 10.0, 10.0])
    tangent_dim = 1  # 7 conditions in R^8

    def fingertip_rows(self, p, hand, point) -> list:
        return [hand[0] - arm.BAR_FRACTION * (p.l1 + p.l2)]

    def end_fingertip(self, subject, theta0, end_point) -> tuple:
        # the bar point at the start's height, clipped to 80 % of the reachable half-height
        _, y0 = arm.fingertip(subject, float(theta0[0]), float(theta0[1]))
        lim = 0.8 * subject.bar_reach
        return subject.bar_x, float(np.clip(y0, -lim, lim))

    def bar_x(self, subject) -> float:
        return subject.bar_x


class Point(TargetManifold):
    """A given fingertip point (x, y): both coordinates fixed."""

    name = Target.POINT
    row_scale = np.array([0.1, 0.1, 10.0, 10.0])
    needs_point = True

    def fingertip_rows(self, p, hand, point) -> list:
        return [hand[0] - point[0], hand[1] - point[1]]

    def end_fingertip(self, subject, theta0, end_point) -> tuple:
        return float(end_point[0]), float(end_point[1])


MANIFOLDS: dict[str, TargetManifold] = {m.name: m for m in (Bar(), Point())}
TARGETS = tuple(MANIFOLDS)


def target_manifold(target: str | TargetManifold) -> TargetManifold:
    return target if isinstance(target, TargetManifold) else MANIFOLDS[target]


def terminal_residual(target, p: arm.ArmParams, q: ca.SX, point: ca.SX) -> ca.SX:
    """The rows of the terminal manifold m(q) = 0 that are not simple bounds."""
    return target_manifold(target).rows(p, q, point)


def manifold(target, p: arm.ArmParams, q: ca.SX, point: ca.SX) -> ca.SX:
    """The full terminal manifold m(q) (Text S1 Eq. 6), for the transversality check."""
    return ca.vertcat(terminal_residual(target, p, q, point), q[2], q[3], q[6], q[7])


def default_end_angles(subject: arm.Subject, theta0: np.ndarray, target, end_point) -> np.ndarray:
    """End posture of the default initial guess (the target's ``end_fingertip``)."""
    x, y = target_manifold(target).end_fingertip(subject, theta0, end_point)
    th1, th2 = arm.inverse_kinematics(subject, x, y)
    return np.array([float(th1), float(th2)])


def _guess_function() -> ca.Function:
    """State and control of a joint-space straight reach with a 7th-order (zero-jerk) profile.

    τ is the inverse dynamics of the profile and μ its second time derivative, so the guess
    satisfies the dynamics and both equilibrium boundary conditions exactly.
    """
    t = ca.SX.sym("t")
    prm = ca.SX.sym("arm", arm.N_ARM_PARAMS)
    th0, thf = ca.SX.sym("th0", 2), ca.SX.sym("thf", 2)
    duration = ca.SX.sym("T")
    s = t / duration
    prof = 35 * s**4 - 84 * s**5 + 70 * s**6 - 20 * s**7
    th = th0 + (thf - th0) * prof
    dth = ca.jacobian(th, t)
    ddth = ca.jacobian(dth, t)
    p = arm.ArmParams(*ca.vertsplit(prm))
    tau = ca.vertcat(*arm.inverse_dynamics(p, th[0], th[1], dth[0], dth[1], ddth[0], ddth[1]))
    dtau = ca.jacobian(tau, t)
    mu = ca.jacobian(dtau, t)
    q = ca.vertcat(th, dth, tau, dtau)
    return ca.Function("guess", [t, prm, th0, thf, duration], [q, mu])


_GUESS: dict[int, ca.Function] = {}  # the guess mapped over K times, per K (a map is not free)


def guess_trajectory(
    subject: arm.Subject, theta0: np.ndarray, theta_end: np.ndarray, duration: float, t: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(q (K, 8), u (K, 2)) of the default guess at times ``t``."""
    f = _GUESS.get(len(t))
    if f is None:
        base = _GUESS[0] if 0 in _GUESS else _GUESS.setdefault(0, _guess_function())
        f = _GUESS[len(t)] = base.map(len(t))
    q, u = f(t.reshape(1, -1), subject.params_vector(), theta0, theta_end, duration)
    return np.asarray(q).T, np.asarray(u).T
