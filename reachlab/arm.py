"""The two-joint arm of Berret et al. 2011 (science.md §1-4).

The dynamics functions work on floats, NumPy arrays (element-wise, for whole trajectories) and
CasADi symbols alike: the OCP builds its NLP from the same code the tests and the motion analysis
evaluate numerically.  ``ArmParams`` fields may themselves be CasADi symbols, so the subject can
enter an NLP as a parameter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import casadi as ca
import numpy as np

from reachlab.errors import ParameterError

G_EARTH = 9.81
DEFAULT_VISCOSITY = ((0.05, 0.025), (0.025, 0.05))
BAR_FRACTION = 0.85  # the bar stands at x = 0.85 L

# Text S1 Eq. 3: (lower, upper) bounds of the state and control.
BOUNDS = {
    "theta1": (-math.pi, math.pi),
    "theta2": (0.0, math.pi),
    "dtheta": (-10.0, 10.0),
    "tau": (-100.0, 100.0),
    "dtau": (-500.0, 500.0),
    "mu": (-5000.0, 5000.0),
}


@dataclass(frozen=True)
class Posture:
    name: str
    theta1_deg: float
    theta2_deg: float
    duration: float  # Table 2 mean movement duration, s

    @property
    def theta(self) -> np.ndarray:
        return np.radians([self.theta1_deg, self.theta2_deg])


# science.md §4: (shoulder, elbow) angles; the paper prints them as "[elbow; shoulder]".
POSTURES: dict[str, Posture] = {
    p.name: p
    for p in (
        Posture("P1", 0.0, 90.0, 0.71),
        Posture("P2", -90.0, 90.0, 0.71),
        Posture("P3", -120.0, 120.0, 0.78),
        Posture("P4", -90.0, 30.0, 0.74),
        Posture("P5", -80.0, 140.0, 0.70),
    )
}


def get_posture(name: str) -> Posture:
    key = name.strip().upper()
    if key not in POSTURES:
        raise ParameterError(f"unknown posture {name!r}; expected one of {', '.join(POSTURES)}")
    return POSTURES[key]


class ArmParams(NamedTuple):
    """Inertial parameters; each field a float or a CasADi symbol."""

    m1: Any
    m2: Any
    l1: Any
    l2: Any
    lc1: Any
    lc2: Any
    I1: Any
    I2: Any
    g: Any
    f11: Any
    f12: Any
    f22: Any


@dataclass(frozen=True)
class Subject:
    """A participant's arm (Winter's table, science.md §2).

    Build it with :meth:`from_anthropometry`; measured segment lengths override the height-based
    ones (and the centres of mass and inertias follow them).
    """

    mass: float
    height: float
    l1: float
    l2: float
    m1: float
    m2: float
    lc1: float
    lc2: float
    I1: float
    I2: float
    g: float = G_EARTH
    viscosity: tuple[tuple[float, float], tuple[float, float]] = field(default=DEFAULT_VISCOSITY)

    @classmethod
    def from_anthropometry(
        cls,
        mass: float = 70.0,
        height: float = 1.76,
        *,
        upper_arm_length: float | None = None,
        forearm_hand_length: float | None = None,
        plane: str = "vertical",
        viscosity: tuple[tuple[float, float], tuple[float, float]] = DEFAULT_VISCOSITY,
    ) -> Subject:
        if not (math.isfinite(mass) and 20.0 <= mass <= 300.0):
            raise ParameterError(f"body mass {mass} kg is outside 20-300 kg")
        if not (math.isfinite(height) and 0.5 <= height <= 2.5):
            raise ParameterError(f"height {height} m is outside 0.5-2.5 m")
        l1 = 0.186 * height if upper_arm_length is None else float(upper_arm_length)
        l2 = (0.146 + 0.108) * height if forearm_hand_length is None else float(forearm_hand_length)
        for name, value in (("upper-arm length", l1), ("forearm+hand length", l2)):
            if not (math.isfinite(value) and 0.05 <= value <= 1.5):
                raise ParameterError(f"{name} {value} m is outside 0.05-1.5 m")
        if plane not in ("vertical", "horizontal"):
            raise ParameterError(f"plane must be 'vertical' or 'horizontal', not {plane!r}")
        m1, m2 = 0.028 * mass, 0.022 * mass
        return cls(
            mass=float(mass),
            height=float(height),
            l1=l1,
            l2=l2,
            m1=m1,
            m2=m2,
            lc1=0.436 * l1,
            lc2=0.682 * l2,  # from the elbow: the paper's "from shoulder" is a misprint
            I1=m1 * (0.322 * l1) ** 2,
            I2=m2 * (0.468 * l2) ** 2,
            g=G_EARTH if plane == "vertical" else 0.0,
            viscosity=viscosity,
        )

    @property
    def L(self) -> float:
        return self.l1 + self.l2

    @property
    def bar_x(self) -> float:
        return BAR_FRACTION * self.L

    @property
    def bar_reach(self) -> float:
        """Half-height of the reachable part of the bar, |y| <= L sqrt(1 - 0.85²)."""
        return self.L * math.sqrt(1.0 - BAR_FRACTION**2)

    @property
    def plane(self) -> str:
        return "horizontal" if self.g == 0.0 else "vertical"

    def params(self) -> ArmParams:
        (f11, f12), (_, f22) = self.viscosity
        return ArmParams(
            self.m1, self.m2, self.l1, self.l2, self.lc1, self.lc2,
            self.I1, self.I2, self.g, f11, f12, f22,
        )  # fmt: skip

    def params_vector(self) -> np.ndarray:
        return np.array(self.params(), dtype=float)


N_ARM_PARAMS = len(ArmParams._fields)


def _lib(*xs: Any) -> Any:
    """CasADi for symbolic arguments, NumPy otherwise."""
    return ca if any(isinstance(x, (ca.SX, ca.MX)) for x in xs) else np


def mass_matrix(p: ArmParams, th2: Any) -> tuple[Any, Any, Any]:
    """Entries (M11, M12, M22) of the symmetric inertia matrix (Text S1 Eq. 2)."""
    cos2 = _lib(th2).cos(th2)
    m22 = p.m2 * p.lc2**2 + p.I2
    m12 = m22 + p.m2 * p.l1 * p.lc2 * cos2
    m11 = p.m1 * p.lc1**2 + p.I1 + m22 + p.m2 * (p.l1**2 + 2 * p.l1 * p.lc2 * cos2)
    return m11, m12, m22


def coriolis(p: ArmParams, th2: Any, dth1: Any, dth2: Any) -> tuple[Any, Any]:
    """The vector C(θ, θ̇) θ̇ with C11 = -2θ̇2 c, C12 = -θ̇2 c, C21 = θ̇1 c, C22 = 0."""
    c = p.m2 * p.l1 * p.lc2 * _lib(th2).sin(th2)
    return -c * (2 * dth1 * dth2 + dth2**2), c * dth1**2


def gravity(p: ArmParams, th1: Any, th2: Any) -> tuple[Any, Any]:
    lib = _lib(th1, th2)
    c1, c12 = lib.cos(th1), lib.cos(th1 + th2)
    return p.g * (p.m1 * p.lc1 * c1 + p.m2 * (p.lc2 * c12 + p.l1 * c1)), p.g * p.m2 * p.lc2 * c12


def inverse_dynamics(
    p: ArmParams, th1: Any, th2: Any, dth1: Any, dth2: Any, ddth1: Any, ddth2: Any
) -> tuple[Any, Any]:
    """τ = M θ̈ + C θ̇ + G + F θ̇."""
    m11, m12, m22 = mass_matrix(p, th2)
    h1, h2 = coriolis(p, th2, dth1, dth2)
    g1, g2 = gravity(p, th1, th2)
    tau1 = m11 * ddth1 + m12 * ddth2 + h1 + g1 + p.f11 * dth1 + p.f12 * dth2
    tau2 = m12 * ddth1 + m22 * ddth2 + h2 + g2 + p.f12 * dth1 + p.f22 * dth2
    return tau1, tau2


def forward_dynamics(
    p: ArmParams, th1: Any, th2: Any, dth1: Any, dth2: Any, tau1: Any, tau2: Any
) -> tuple[Any, Any]:
    """θ̈ = M⁻¹ (τ − C θ̇ − G − F θ̇), with the 2×2 inverse written out (M is always invertible)."""
    m11, m12, m22 = mass_matrix(p, th2)
    h1, h2 = coriolis(p, th2, dth1, dth2)
    g1, g2 = gravity(p, th1, th2)
    r1 = tau1 - h1 - g1 - p.f11 * dth1 - p.f12 * dth2
    r2 = tau2 - h2 - g2 - p.f12 * dth1 - p.f22 * dth2
    det = m11 * m22 - m12**2
    return (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det


def fingertip(p: ArmParams | Subject, th1: Any, th2: Any) -> tuple[Any, Any]:
    lib = _lib(th1, th2)
    return (
        p.l1 * lib.cos(th1) + p.l2 * lib.cos(th1 + th2),
        p.l1 * lib.sin(th1) + p.l2 * lib.sin(th1 + th2),
    )


def fingertip_jacobian(p: ArmParams | Subject, th1: Any, th2: Any) -> np.ndarray:
    """∂(x, y)/∂(θ1, θ2) of the fingertip (NumPy), shape (..., 2, 2)."""
    s1, s12 = np.sin(th1), np.sin(np.add(th1, th2))
    c1, c12 = np.cos(th1), np.cos(np.add(th1, th2))
    return np.stack(
        [
            np.stack([-p.l1 * s1 - p.l2 * s12, -p.l2 * s12], axis=-1),
            np.stack([p.l1 * c1 + p.l2 * c12, p.l2 * c12], axis=-1),
        ],
        axis=-2,
    )


def elbow(p: ArmParams | Subject, th1: Any) -> tuple[Any, Any]:
    lib = _lib(th1)
    return p.l1 * lib.cos(th1), p.l1 * lib.sin(th1)


def inverse_kinematics(
    p: ArmParams | Subject, x: np.ndarray | float, y: np.ndarray | float
) -> tuple[np.ndarray, np.ndarray]:
    """Joint angles of a fingertip position (paper Eq. 1, the branch with θ2 ≥ 0).

    Points out of reach are clipped to the workspace boundary (θ2 = 0 or π) rather than
    returning NaN, since measured fingertips sit a little off the model's segment lengths.
    """
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    cos2 = (x**2 + y**2 - p.l1**2 - p.l2**2) / (2 * p.l1 * p.l2)
    th2 = np.arccos(np.clip(cos2, -1.0, 1.0))
    th1 = np.arctan2(y, x) - np.arctan2(p.l2 * np.sin(th2), p.l1 + p.l2 * np.cos(th2))
    th1 = (th1 + np.pi) % (2 * np.pi) - np.pi
    return th1, th2


def equilibrium_torque(subject: Subject, theta: np.ndarray) -> np.ndarray:
    """Torques holding the arm still at ``theta`` (start and end states of the task)."""
    g1, g2 = gravity(subject.params(), float(theta[0]), float(theta[1]))
    return np.array([g1, g2])
