"""Parsimony: a pure cost the trials cannot tell from the best mix is reported instead of it.

The search minimises Φ1 over all mixes, so with noisy trials the best mix always fits a little
better than the pure cost that made them: its extra weights chase the noise.  On the second
generator's pure-energy set the best mix was 72 % energy / 26 % geodesic at Φ1 7.12 mm, energy
alone 7.46 mm, while Φ1 moves by ~2 mm from one trial resample to the next
(``bench/results/calibration_notes.md``).  A one-sided *paired* bootstrap over the trials
decides: both candidates' paths are held and scored against the same resampled mean paths;
when the pure cost fits at least as well on a share ≥ 1 − level of the resamples, the data
cannot say the mix fits better, and the simpler answer is reported.  The best mix is kept in
the report.  No OCP solve: every term re-scores paths already simulated.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from reachlab.ioc.conditions import Condition, resample_conditions
from reachlab.ioc.metrics import Phi1

if TYPE_CHECKING:
    from reachlab.ioc.inner import SolveRecord

PARSIMONY_LEVEL = 0.9
PARSIMONY_RESAMPLES = 200
PARSIMONY_SEED = 20110  # fixed: the same fit gives the same answer in any process
PARSIMONY_RULE = (
    "a pure cost is reported instead of the best mix when, scored against the same trial "
    f"resamples ({PARSIMONY_RESAMPLES}, with replacement within each condition), it fits at "
    f"least as well as the mix on ≥ {1 - PARSIMONY_LEVEL:.0%} of them: a one-sided paired "
    f"bootstrap test at level {PARSIMONY_LEVEL} cannot say the mix fits better (Φ1 only)"
)


def paired_test(
    conditions: Sequence[Condition],
    mix_hands: Sequence[np.ndarray],
    pure_hands: Sequence[np.ndarray],
    *,
    resamples: int = PARSIMONY_RESAMPLES,
    level: float = PARSIMONY_LEVEL,
    seed: int = PARSIMONY_SEED,
) -> dict[str, Any]:
    """Φ1(pure) − Φ1(mix) on trial resamples, both candidates' paths held (one per condition,
    in the order of ``conditions``, on the trials' normalised times).  ``not_worse``: the share
    of resamples where the pure cost fits at least as well; ``simpler``: whether that share
    reaches 1 − ``level``."""
    if len(mix_hands) != len(conditions) or len(pure_hands) != len(conditions):
        raise ValueError("one path per condition for each candidate")
    diffs = np.empty(resamples)
    for k in range(resamples):
        refs = [Phi1(c.paths) for c in resample_conditions(conditions, seed, k)]
        pure = np.mean([m.errors(np.asarray(h)).phi for m, h in zip(refs, pure_hands, strict=True)])
        mix = np.mean([m.errors(np.asarray(h)).phi for m, h in zip(refs, mix_hands, strict=True)])
        diffs[k] = pure - mix
    not_worse = float(np.mean(diffs <= 0.0))
    return {
        "resamples": resamples,
        "level": level,
        "not_worse": not_worse,
        "difference_quantiles": {
            str(round(q, 6)): float(np.quantile(diffs, q)) for q in (1 - level, 0.5, level)
        },
        "simpler": bool(not_worse >= 1.0 - level - 1e-12),
    }


def paired_test_of(
    conditions: Sequence[Condition],
    mix: Sequence[SolveRecord],
    pure: Sequence[SolveRecord],
) -> dict[str, Any]:
    """``paired_test`` on two evaluations' solve records (the paths they were scored on),
    matched to ``conditions`` by name."""
    by_name = [{r.name: r.hand for r in records} for records in (mix, pure)]
    names = [c.name for c in conditions]
    return paired_test(conditions, *([hands[n] for n in names] for hands in by_name))
