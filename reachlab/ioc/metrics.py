"""The two fitting metrics of the inverse optimal control (science.md §6, Text S2 §4.1).

Φ1 compares a simulated fingertip path with the condition's *average* measured path through the
shared ``reachlab.features`` errors; Φ2 is the negative log-likelihood of the simulated
(t, x, y) trajectory under a Gaussian mixture fitted to all measured trials of the condition.
Both are built once per condition (the GMM fit is the expensive part) and then evaluated for
every inner solve, so they are small picklable objects sent to the worker processes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from sklearn.mixture import GaussianMixture

from reachlab.errors import ParameterError
from reachlab.features import (
    cartesian_error,
    curvature_error,
    resample_arclength,
    resample_uniform,
)

N_SAMPLES = 200  # samples per trajectory (time-normalised), as in the paper
GMM_COMPONENTS = 5


def time_normalised(t: np.ndarray, path: np.ndarray, n: int = N_SAMPLES) -> np.ndarray:
    """A trajectory resampled on ``n`` equally spaced normalised times (cubic spline)."""
    return resample_uniform(np.asarray(t, dtype=float), np.asarray(path, dtype=float), n)[1]


def arclength_samples(path: np.ndarray, n: int = N_SAMPLES) -> np.ndarray:
    """(n, 3) samples (t, x, y) equally spaced in arc length of a time-normalised path.

    ``path`` is sampled at equally spaced normalised times in [0, 1]; the time of each arc-length
    sample is read back from the path (Text S2 §4.1.2: "the time was then retrieved from it").
    """
    t = np.linspace(0.0, 1.0, len(path))
    return resample_arclength(path, n, carry=t)[:, [2, 0, 1]]


@dataclass
class PathErrors:
    e_cart: float
    e_curv: float
    phi: float


class Phi1:
    """Φ1 = E_Cart + E_Curv against the average measured path (m)."""

    name = "phi1"

    def __init__(self, paths: list[np.ndarray]) -> None:
        if not paths:
            raise ParameterError("a condition needs at least one measured trial")
        self.reference = np.mean([np.asarray(p, dtype=float) for p in paths], axis=0)

    def errors(self, simulated: np.ndarray) -> PathErrors:
        """``simulated``: (N_SAMPLES, 2) path on the same normalised times as the trials."""
        e_cart = cartesian_error(simulated, self.reference)
        e_curv = curvature_error(simulated, self.reference)
        return PathErrors(e_cart, e_curv, e_cart + e_curv)


class Phi2(Phi1):
    """Φ2 = −log L of the simulated (t, x, y) samples under the condition's GMM (K = 5).

    EM is initialised by k-means (scikit-learn's ``init_params="kmeans"``); the log-likelihood
    of the trajectory is the sum over its arc-length samples.  E_Cart/E_Curv are reported too.
    """

    name = "phi2"

    def __init__(
        self, paths: list[np.ndarray], *, components: int = GMM_COMPONENTS, seed: int = 0
    ) -> None:
        super().__init__(paths)
        data = np.vstack([arclength_samples(p) for p in paths])
        k = min(components, len(data))
        self.gmm = GaussianMixture(
            n_components=k, covariance_type="full", init_params="kmeans", random_state=seed,
            reg_covar=1e-8, max_iter=500,
        ).fit(data)  # fmt: skip

    def nll(self, simulated: np.ndarray) -> float:
        return float(-self.gmm.score_samples(arclength_samples(simulated)).sum())

    def errors(self, simulated: np.ndarray) -> PathErrors:
        base = super().errors(simulated)
        return PathErrors(base.e_cart, base.e_curv, self.nll(simulated))


def make_metric(name: str, paths: list[np.ndarray]) -> Phi1:
    if name == "phi1":
        return Phi1(paths)
    if name == "phi2":
        return Phi2(paths)
    raise ParameterError(f"unknown metric {name!r}; expected 'phi1' or 'phi2'")
