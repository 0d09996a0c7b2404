"""The parsimony rule's paired test (``reachlab.ioc.parsimony``) against what it must say on
paths whose comparison is known: the same path ties on every resample; a path far outside the
trials' spread never fits as well; between them, the share falls as the offset grows."""

from __future__ import annotations

import numpy as np

from reachlab.ioc.conditions import Condition
from reachlab.ioc.metrics import N_SAMPLES
from reachlab.ioc.parsimony import PARSIMONY_LEVEL, paired_test


def _conditions(noise_m: float = 0.002, trials: int = 5) -> tuple[list[Condition], list]:
    """Three straight reaches, each recorded ``trials`` times with white noise."""
    rng = np.random.default_rng(4)
    s = np.linspace(0.0, 1.0, N_SAMPLES)[:, None]
    conds, means = [], []
    for k, start in enumerate([(0.2, -0.3), (0.1, -0.4), (0.3, -0.2)]):
        a, b = np.array(start), np.array([0.55, 0.25])
        base = a + s * (b - a) + 0.03 * np.sin(np.pi * s) * np.array([[-1.0, 1.0]])
        paths = [base + rng.normal(0.0, noise_m, base.shape) for _ in range(trials)]
        conds.append(Condition(name=f"P{k + 1}", theta0=np.zeros(2), duration=0.8, paths=paths))
        means.append(np.mean(paths, axis=0))
    return conds, means


def test_the_same_path_is_never_worse_and_a_far_path_always_is() -> None:
    conds, means = _conditions()
    same = paired_test(conds, means, [m.copy() for m in means], resamples=50)
    assert same["not_worse"] == 1.0 and same["simpler"]
    # 20 mm off along the normal, ten times the noise: worse on every resample
    normal = np.array([0.7, 0.7])
    far = paired_test(conds, means, [m + 0.02 * normal for m in means], resamples=50)
    assert far["not_worse"] == 0.0 and not far["simpler"]
    assert far["difference_quantiles"]["0.5"] > 0.015


def test_the_share_falls_with_the_offset_and_the_verdict_with_it() -> None:
    conds, means = _conditions()
    bend = np.sin(np.pi * np.linspace(0.0, 1.0, N_SAMPLES))[:, None] * np.array([[-0.7, 0.7]])
    shares = [
        paired_test(conds, means, [m + d * bend for m in means], resamples=100)["not_worse"]
        for d in (0.0, 0.0005, 0.002, 0.008)
    ]
    assert shares == sorted(shares, reverse=True) and shares[0] == 1.0 and shares[-1] == 0.0
    verdicts = [s >= 1 - PARSIMONY_LEVEL for s in shares]
    assert verdicts[0] and not verdicts[-1]
