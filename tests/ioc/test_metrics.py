"""Φ1 and Φ2 against closed forms (no OCP needed)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from reachlab.errors import ParameterError
from reachlab.ioc import Condition, Phi1, Phi2, make_metric, nearest_posture
from reachlab.ioc.metrics import arclength_samples, time_normalised

GRID = np.linspace(0.0, 1.0, 200)


def _line(offset: float = 0.0) -> np.ndarray:
    """A straight 30 cm horizontal reach with a minimum-jerk time course."""
    s = 10 * GRID**3 - 15 * GRID**4 + 6 * GRID**5
    return np.column_stack([0.2 + 0.3 * s, np.full_like(s, offset)])


def test_phi1_is_the_offset_of_a_parallel_path() -> None:
    metric = Phi1([_line(-0.001), _line(0.001)])  # average: the line y = 0
    err = metric.errors(_line(0.004))
    assert err.e_cart == pytest.approx(0.004, abs=1e-12)
    assert err.e_curv == pytest.approx(0.0, abs=1e-12)  # both straight: same chord distances
    assert err.phi == pytest.approx(0.004, abs=1e-12)
    assert metric.errors(_line(0.0)).phi == pytest.approx(0.0, abs=1e-12)


def test_phi1_curvature_term_of_a_half_sine_bulge() -> None:
    bulge = _line()
    h = 0.02
    bulge[:, 1] = h * np.sin(np.pi * (bulge[:, 0] - 0.2) / 0.3)  # same chord, peak height h
    metric = Phi1([_line()])
    err = metric.errors(bulge)
    assert err.e_curv == pytest.approx(h, rel=1e-3)  # |d_s(sim) − 0| peaks at the top (sampled)
    assert err.e_cart == pytest.approx(h, rel=1e-3)  # farthest point from the straight path
    # a bulge the other way (convex) against a concave reference: both curvatures add up
    err2 = Phi1([bulge]).errors(bulge * [1, -1])
    assert err2.e_curv == pytest.approx(2 * h, rel=1e-3)


def test_arclength_samples_are_equally_spaced_and_keep_time() -> None:
    path = _line()  # fast in the middle, slow at the ends
    samples = arclength_samples(path, 101)
    steps = np.linalg.norm(np.diff(samples[:, 1:], axis=0), axis=1)
    assert np.allclose(steps, 0.3 / 100, rtol=1e-6)
    # time of the arc-length midpoint: minimum-jerk s(t) = 1/2 at t = 1/2
    assert samples[50, 0] == pytest.approx(0.5, abs=1e-3)
    assert samples[0, 0] == 0.0 and samples[-1, 0] == pytest.approx(1.0)
    # a hand that never moves stays at its start for the whole (normalised) time
    still = arclength_samples(np.full((200, 2), 0.3), 101)
    assert np.array_equal(still[:, 1:], np.full((101, 2), 0.3))
    assert np.allclose(still[:, 0], np.linspace(0.0, 1.0, 101))


def test_phi2_matches_the_mixture_density_computed_by_hand() -> None:
    rng = np.random.default_rng(3)
    trials = [_line(rng.normal(0, 0.003)) + rng.normal(0, 1e-3, (200, 2)) for _ in range(12)]
    metric = Phi2(trials)
    gmm = metric.gmm
    assert gmm.n_components == 5 and gmm.converged_
    sim = _line(0.001)
    pts = arclength_samples(sim)
    dens = sum(
        w * multivariate_normal(m, c).pdf(pts)
        for w, m, c in zip(gmm.weights_, gmm.means_, gmm.covariances_, strict=True)
    )
    assert metric.errors(sim).phi == pytest.approx(-np.log(dens).sum(), rel=1e-9)
    # a path 2 cm off the recorded ones is far less likely than one amid them
    assert metric.nll(_line(0.02)) > metric.nll(sim) + 100


def test_time_normalisation_resamples_a_trajectory_exactly() -> None:
    t = np.linspace(0.0, 0.7, 71)
    path = np.column_stack([t**2, 1 - t])
    out = time_normalised(t, path)
    tt = np.linspace(0.0, 0.7, 200)
    assert np.allclose(out, np.column_stack([tt**2, 1 - tt]), atol=1e-12)


def test_metric_and_condition_errors_are_clear() -> None:
    with pytest.raises(ParameterError, match="metric"):
        make_metric("phi3", [_line()])
    with pytest.raises(ParameterError, match="no measured trial"):
        Condition("P1", np.zeros(2), 0.7, [])
    with pytest.raises(ParameterError, match="trial 1"):
        Condition("P1", np.zeros(2), 0.7, [_line(), np.zeros((10, 3))])
    with pytest.raises(ParameterError, match="duration"):
        Condition("P1", np.zeros(2), -1.0, [_line()])
    c = Condition("P1", [0.0, 1.5], 0.7, [_line()[::2]])  # 100 samples: brought onto 200
    assert c.paths[0].shape == (200, 2)


def test_nearest_posture_by_joint_angles() -> None:
    assert nearest_posture(np.radians([-88.0, 93.0])) == "P2"
    assert nearest_posture(np.radians([-85.0, 135.0])) == "P5"
    assert nearest_posture(np.radians([2.0, 85.0])) == "P1"
