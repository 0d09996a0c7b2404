"""The noise term of a candidate mix's excess (reachlab.ioc.excess) against closed forms."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from reachlab.features import signed_chord_distance
from reachlab.ioc.conditions import Condition, resample_conditions
from reachlab.ioc.excess import ExcessNoise, _Reference, rank_quantile
from reachlab.ioc.metrics import Phi1

N = 200


def _line(y: float) -> np.ndarray:
    """A straight horizontal path at height y (m): its E_Curv against another is 0."""
    return np.column_stack([np.linspace(0.0, 0.3, N), np.full(N, y)])


def test_the_prepared_reference_scores_as_phi1() -> None:
    rng = np.random.default_rng(3)
    s = np.linspace(0, 1, N)[:, None]
    base = np.hstack([0.3 * s, 0.08 * np.sin(np.pi * s)])
    trials = [base + rng.normal(0, 0.004, 2) + 0.01 * rng.normal() * s**2 for _ in range(6)]
    ref = _Reference(trials)
    for k in range(5):
        sim = base + 0.02 * rng.normal() * np.sin(2 * np.pi * s) + rng.normal(0, 0.003, 2)
        got = ref.phi(shapely.points(sim), signed_chord_distance(sim))
        assert got == pytest.approx(Phi1(trials).errors(sim).phi, rel=1e-12, abs=1e-15), k


def test_the_noise_term_of_a_shifted_path_is_its_closed_form() -> None:
    # trials: horizontal lines at heights e_i; the fit α* sits at their mean ē (Φ* = 0) and
    # every resample's refit fits its own mean exactly (min Φ_b = 0).  A candidate at ē + s
    # then has Φ = |s| and Φ_b = |ē + s − ē_b|: S_b = |ē + s − ē_b| − |s|, which for |s| beyond
    # every |ē_b − ē| is −sign(s)(ē_b − ē), first order in the noise, while at α* it is |ē_b − ē|
    rng = np.random.default_rng(7)
    heights = rng.normal(0.0, 0.015, 10)
    cond = Condition("P1", np.zeros(2), 1.0, paths=[_line(e) for e in heights])
    seed, level, indices = 5, 0.9, range(40)
    means = np.array(
        [np.mean([p[0, 1] for p in resample_conditions([cond], seed, k)[0].paths]) for k in indices]
    )
    e_bar = float(heights.mean())
    noise = ExcessNoise(seed, tuple((k, 0.0) for k in indices), 0.0, level,
                        gains=tuple(np.abs(means - e_bar)))  # fmt: skip
    score = noise.scorer([cond])
    at_optimum = score([_line(e_bar)])
    # the 37th smallest of 40 (⌈41 × 0.9⌉): a fresh draw stays under it with probability ≥ 0.9
    assert at_optimum == pytest.approx(np.sort(np.abs(means - e_bar))[36], rel=1e-9)
    assert at_optimum == pytest.approx(noise.at_optimum, rel=1e-9)
    for s in (0.05, -0.05):
        expected = float(np.sort(-np.sign(s) * (means - e_bar))[36])
        assert score([_line(e_bar + s)]) == pytest.approx(max(0.0, expected), rel=1e-9, abs=1e-12)
    # the spread of the resample means, not the sign, sets the first-order term: both ways
    # it is about z_0.9 standard errors of the mean, far above the local term's size
    se = float(heights.std(ddof=1) / np.sqrt(len(heights)))
    far = score([_line(e_bar + 0.05)])
    assert 0.6 * 1.28 * se < far < 1.6 * 1.28 * se


def test_no_noise_term_without_two_used_resamples() -> None:
    one = {"seed": 0, "level": 0.9, "resamples": [{"index": 0, "status": "converged",
                                                   "phi": 1e-3, "phi_gain": 0.0}]}  # fmt: skip
    assert ExcessNoise.from_uncertainty(one, 1e-3) is None
    two = {**one, "resamples": one["resamples"] + [
        {"index": 1, "status": "failed", "phi": 1e-3, "phi_gain": 0.0}]}  # fmt: skip
    assert ExcessNoise.from_uncertainty(two, 1e-3) is None  # a failed resample is not used


@pytest.mark.parametrize("b", [10, 20, 50])
def test_the_rank_quantile_covers_a_fresh_draw_at_the_level(b: int) -> None:
    # exchangeable draws: a fresh one stays under the k-th smallest of b with probability
    # k / (b + 1) exactly; k = ⌈(b + 1)·0.9⌉ makes that ≥ 0.9, where the interpolated
    # quantile falls short at small b (≈ 0.83 at b = 10)
    rng = np.random.default_rng(b)
    draws = rng.standard_normal((40_000, b + 1))
    under = np.mean([x[-1] <= rank_quantile(x[:-1], 0.9) for x in draws])
    k = int(np.ceil((b + 1) * 0.9))
    assert under == pytest.approx(k / (b + 1), abs=0.006)
    assert under >= 0.9 - 0.006
    if b == 10:
        interpolated = np.mean(draws[:, -1] <= np.quantile(draws[:, :-1], 0.9, axis=1))
        assert interpolated < 0.85


def test_the_pruned_cartesian_error_is_the_exact_one() -> None:
    # the points whose distance to the full data's path is more than 2M below the largest
    # cannot hold the maximum against a path whose vertices moved by at most M: the same
    # E_Cart with them left out, on resample-like mean paths and simulated ones crossing them
    rng = np.random.default_rng(11)
    s = np.linspace(0, 1, N)[:, None]
    for case in range(30):
        base = np.hstack([0.3 * s, 0.08 * np.sin(np.pi * s)])
        trials = [base + rng.normal(0, 0.01, 2) * s + rng.normal(0, 0.004) * s**3
                  for _ in range(8)]  # fmt: skip
        full = _Reference(trials)
        resampled = _Reference([trials[i] for i in rng.integers(0, 8, 8)])
        shift = float(np.hypot(*(resampled.path - full.path).T).max())
        sim = base + rng.normal(0, 0.01) * np.sin(rng.integers(1, 4) * np.pi * s)
        pts, chord = shapely.points(sim), signed_chord_distance(sim)
        near = (shapely.distance(pts, full.line), shift)
        assert resampled.phi(pts, chord, near) == resampled.phi(pts, chord), case
        assert resampled.phi(pts, chord) == pytest.approx(Phi1([resampled.path]).errors(sim).phi)
