"""Synthetic recordings with known cost weights, for testing and benchmarking the IOC.

Each condition's nominal movement is the OCP optimum for the true weights.  Trials vary around it
the way recordings do: the start posture is offset (N(0, posture_sd) per joint) and the end point
moves along the bar (N(0, endpoint_sd)), both blended in with a minimum-jerk time course; the
fingertip is sampled at 100 Hz with Gaussian marker noise and low-pass filtered (4th-order 10 Hz
Butterworth, zero lag) as the motion analysis does, then time-normalised to 200 samples.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.signal import butter, filtfilt

from reachlab.arm import Subject, fingertip, fingertip_jacobian, get_posture
from reachlab.features import min_jerk
from reachlab.ioc.conditions import Condition
from reachlab.ioc.metrics import N_SAMPLES
from reachlab.modes import Target

RATE_HZ = 100.0


def synthetic_conditions(
    subject: Subject,
    weights: np.ndarray,
    postures: Sequence[str] = ("P1", "P2", "P3", "P4", "P5"),
    *,
    trials: int = 10,
    noise_mm: float = 2.0,
    endpoint_sd: float = 0.01,
    posture_sd_deg: float = 1.0,
    seed: int = 0,
    nodes: int | None = None,
    target: str = "bar",
) -> tuple[list[Condition], list]:
    """(conditions, nominal OCP solutions) for the given true weights."""
    from reachlab.ocp import get_solver

    rng = np.random.default_rng(seed)
    solver = get_solver(target, nodes, "smooth")
    b, a = butter(4, 10.0 / (RATE_HZ / 2))
    conditions, nominal = [], []
    for name in postures:
        post = get_posture(name)
        sol = solver.solve(np.asarray(weights, dtype=float), subject, post.theta, post.duration)
        if not sol.converged:
            raise RuntimeError(f"synthetic data: the OCP from {name} did not converge")
        nominal.append(sol)
        n = round(post.duration * RATE_HZ) + 1
        s = np.linspace(0.0, 1.0, n)
        th_nom = np.column_stack(
            [np.interp(s, sol.t / sol.t[-1], sol.theta[:, k]) for k in range(2)]
        )
        jac = fingertip_jacobian(subject, *th_nom[-1])
        paths, starts = [], []
        for _ in range(trials):
            d_start = np.radians(rng.normal(0.0, posture_sd_deg, 2))
            d_end = np.linalg.solve(jac, [0.0, rng.normal(0.0, endpoint_sd)])
            blend = min_jerk(s)[:, None]
            th = th_nom + (1 - blend) * d_start + blend * d_end
            hx, hy = fingertip(subject, th[:, 0], th[:, 1])
            hand = np.column_stack([hx, hy]) + rng.normal(0.0, noise_mm * 1e-3, (n, 2))
            # pad with the rest posture so the filter sees the arm still before and after
            pad = 40
            padded = np.vstack([np.repeat(hand[:1], pad, 0), hand, np.repeat(hand[-1:], pad, 0)])
            hand = filtfilt(b, a, padded, axis=0)[pad:-pad]
            grid = np.linspace(0.0, 1.0, N_SAMPLES)
            paths.append(np.column_stack([np.interp(grid, s, hand[:, k]) for k in range(2)]))
            starts.append(post.theta + d_start)
        conditions.append(
            Condition(
                name=name,
                theta0=np.mean(starts, axis=0),
                duration=post.duration,
                paths=paths,
                end_point=tuple(np.mean([p[-1] for p in paths], axis=0))
                if Target.of(target) is Target.POINT
                else None,
            )
        )
    return conditions, nominal
