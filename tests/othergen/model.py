"""The arm of Berret et al. (2011), written from ``shared/docs/science.md`` §1–5 alone.

Independent of ``reachlab``'s forward model on purpose: the second generator of issue 21 must
not share its mistakes.  Symbolic (CasADi SX) so the transcription can differentiate it.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

G_ACC = 9.81
COSTS = (
    "hand_jerk",
    "angle_jerk",
    "angle_acceleration",
    "torque_change",
    "torque",
    "geodesic",
    "energy",
    "effort",
)
# Text S1 Eq. 3
BOUNDS = {
    "theta1": (-np.pi, np.pi),
    "theta2": (0.0, np.pi),
    "omega": 10.0,
    "tau": 100.0,
    "dtau": 500.0,
    "mu": 5000.0,
}
# Table 2 of the paper (θ1 shoulder, θ2 elbow, degrees; mean duration, s)
POSTURES = {
    "P1": ((0.0, 90.0), 0.71),
    "P2": ((-90.0, 90.0), 0.71),
    "P3": ((-120.0, 120.0), 0.78),
    "P4": ((-90.0, 30.0), 0.74),
    "P5": ((-80.0, 140.0), 0.70),
}
BAR_FRACTION = 0.85


@dataclass(frozen=True)
class Arm:
    """Table S1 (Winter 1990) from body mass (kg) and height (m); viscosity as science.md §2."""

    mass: float = 70.0
    height: float = 1.76
    f11: float = 0.05
    f12: float = 0.025
    f22: float = 0.05
    gravity: float = G_ACC

    @property
    def m1(self) -> float:
        return 0.028 * self.mass

    @property
    def m2(self) -> float:
        return 0.022 * self.mass

    @property
    def l1(self) -> float:
        return 0.186 * self.height

    @property
    def l2(self) -> float:
        return (0.146 + 0.108) * self.height

    @property
    def forearm(self) -> float:
        """Elbow to wrist (Winter's forearm), where the wrist marker sits."""
        return 0.146 * self.height

    @property
    def lc1(self) -> float:
        return 0.436 * self.l1

    @property
    def lc2(self) -> float:
        return 0.682 * self.l2  # from the elbow (the paper's "from shoulder" is a misprint)

    @property
    def i1(self) -> float:
        return self.m1 * (0.322 * self.l1) ** 2

    @property
    def i2(self) -> float:
        return self.m2 * (0.468 * self.l2) ** 2

    @property
    def length(self) -> float:
        return self.l1 + self.l2

    @property
    def bar_x(self) -> float:
        return BAR_FRACTION * self.length

    # --- mechanics (work for CasADi symbols and for floats) -------------------------------
    def mass_matrix(self, th):
        c2 = ca.cos(th[1])
        a = self.m2 * self.lc2**2 + self.i2
        m11 = (
            self.m1 * self.lc1**2
            + self.i1
            + a
            + self.m2 * (self.l1**2 + 2 * self.l1 * self.lc2 * c2)
        )
        m12 = a + self.m2 * self.l1 * self.lc2 * c2
        return ca.vertcat(ca.horzcat(m11, m12), ca.horzcat(m12, a))

    def coriolis_times_velocity(self, th, om):
        c = self.m2 * self.l1 * self.lc2 * ca.sin(th[1])
        return ca.vertcat(-2 * om[1] * c * om[0] - om[1] * c * om[1], om[0] * c * om[0])

    def gravity_torque(self, th):
        g, c1, c12 = self.gravity, ca.cos(th[0]), ca.cos(th[0] + th[1])
        g2 = g * self.m2 * self.lc2 * c12
        return ca.vertcat(g * (self.m1 * self.lc1 * c1 + self.m2 * self.l1 * c1) + g2, g2)

    def viscosity(self, om):
        return ca.vertcat(self.f11 * om[0] + self.f12 * om[1], self.f12 * om[0] + self.f22 * om[1])

    def angle_acceleration(self, x):
        """θ̈ from τ = M θ̈ + C θ̇ + G + F θ̇ (state x = θ, θ̇, τ, τ̇)."""
        th, om, tau = x[0:2], x[2:4], x[4:6]
        rhs = (
            tau
            - self.coriolis_times_velocity(th, om)
            - self.gravity_torque(th)
            - self.viscosity(om)
        )
        return ca.solve(self.mass_matrix(th), rhs)

    def fingertip(self, th):
        return ca.vertcat(
            self.l1 * ca.cos(th[0]) + self.l2 * ca.cos(th[0] + th[1]),
            self.l1 * ca.sin(th[0]) + self.l2 * ca.sin(th[0] + th[1]),
        )

    def inverse_kinematics(self, px: float, py: float) -> np.ndarray:
        """Elbow-down branch (θ2 ≥ 0) of a fingertip point, paper Eq. 1."""
        c2 = (px**2 + py**2 - self.l1**2 - self.l2**2) / (2 * self.l1 * self.l2)
        th2 = float(np.arccos(np.clip(c2, -1.0, 1.0)))
        th1 = float(
            np.arctan2(py, px) - np.arctan2(self.l2 * np.sin(th2), self.l1 + self.l2 * np.cos(th2))
        )
        return np.array([th1, th2])


class Symbols:
    """The explicit dynamics and the eight integrands as CasADi Functions of (x, μ)."""

    def __init__(self, arm: Arm, geodesic_eps: float) -> None:
        x = ca.SX.sym("x", 8)
        u = ca.SX.sym("u", 2)
        th, om, tau, dtau = x[0:2], x[2:4], x[4:6], x[6:8]
        acc = arm.angle_acceleration(x)
        xdot = ca.vertcat(om, acc, dtau, u)
        self.f = ca.Function("f", [x, u], [xdot])
        # θ⃛ and the hand jerk are time derivatives along the flow: d/dt g(x) = ∂g/∂x · ẋ
        jerk = ca.jtimes(acc, x, xdot)
        tip = arm.fingertip(th)
        tip_vel = ca.jtimes(tip, x, xdot)
        tip_acc = ca.jtimes(tip_vel, x, xdot)
        tip_jerk = ca.jtimes(tip_acc, x, xdot)
        power = om * tau
        kinetic2 = ca.dot(om, ca.mtimes(arm.mass_matrix(th), om))
        # geodesic: sqrt(v + ε²) − ε is smooth at rest, zero there, and within ε of sqrt(v)
        geodesic = ca.sqrt(kinetic2 + geodesic_eps**2) - geodesic_eps
        smooth = {
            "hand_jerk": ca.sumsqr(tip_jerk),
            "angle_jerk": ca.sumsqr(jerk),
            "angle_acceleration": ca.sumsqr(acc),
            "torque_change": ca.sumsqr(dtau),
            "torque": ca.sumsqr(tau),
            "geodesic": geodesic,
            "effort": ca.sumsqr(u),
        }
        self.smooth = {k: ca.Function(k, [x, u], [v]) for k, v in smooth.items()}
        self.power = ca.Function("power", [x], [power])
        self.abs_power = ca.Function("abs_power", [x], [ca.sum1(ca.fabs(power))])
        self.gravity = ca.Function("G", [x[0:2]], [arm.gravity_torque(th)])
        self.tip = ca.Function("tip", [x[0:2]], [tip])
        self.acc = ca.Function("acc", [x], [acc])
        self.tip_vel = ca.Function("tip_vel", [x, u], [tip_vel])
        # one RK4 step of length h, and n steps (for sampling between the stage nodes)
        h = ca.SX.sym("h")
        k1 = self.f(x, u)
        k2 = self.f(x + h / 2 * k1, u)
        k3 = self.f(x + h / 2 * k2, u)
        k4 = self.f(x + h * k3, u)
        self.rk4 = ca.Function("rk4", [x, u, h], [x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
        fine = x
        steps = 16
        for _ in range(steps):
            fine = self.rk4(fine, u, h / steps)
        self.flow = ca.Function("flow", [x, u, h], [fine])
