"""The noise in a candidate mix's excess Φ(α) − Φ*, from the bootstrap over trials.

The identifiability set is the mixes a true one could be: {α : Φ(α) − Φ* ≤ g(α) + noise(α)},
with g the processing gap (``reachlab.ioc.uncertainty.anchors``) and noise(α) how much the
trials' sampling noise alone can raise the excess of a true α.  Write the noise-free recordings
of the truth α_t as Φ0 (its optimum α°, Φ0(α_t) − Φ0(α°) = g(α_t)) and the recorded ones as Φ:

    Φ(α_t) − min Φ = g(α_t) + {[Φ(α_t) − min Φ] − [Φ0(α_t) − min Φ0]}.

The braces hold two parts: the difference of Φ between α_t and α° moves with the noise to
first order when α_t is far from α° (the end heights a draw of trials happens to share), and
the fit gains a little from the noise near its optimum (second order).  The bootstrap plays
the same game with the full data as Φ0 and the resample b as Φ:

    S_b(α) = [Φ_b(α) − min Φ_b] − [Φ(α) − Φ*],

min Φ_b the lowest Φ_b seen (the resample's refit from α*, or α itself); noise(α) is the
``level``-quantile of S_b(α), taken as the ⌈(B + 1)·level⌉-th smallest (``rank_quantile``).
At α = α* it is the first floor of ``uncertainty``
(Φ_b(α*) − min Φ_b, the gain of a refit); away from α* it grows with the spread of the
difference, which that floor missed: a pure angle-jerk subject whose trials ended along angle
acceleration's end heights looked 4.6 mm worse than its fit against a floor of 2.3 mm
(``bench/redraw.py``).  Every term is a re-scoring of paths already simulated against
resampled trials: no OCP solve.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from reachlab.features import signed_chord_distance
from reachlab.ioc.conditions import Condition, resample_conditions

EXCESS_RULE = (
    "noise(α) = level-quantile (the ⌈(B+1)·level⌉-th of the B values) over bootstrap "
    "resamples b of [Φ_b(α) − min Φ_b] − [Φ(α) − Φ*] "
    "(min Φ_b: the resample's refit, or α itself if lower): how much the trials' sampling noise "
    "alone raises the excess of a true α; at α* the bootstrap's floor, growing away from it "
    "with the spread of the Φ difference between α and α*"
)


def rank_quantile(values: Sequence[float], level: float) -> float:
    """The ⌈(B + 1)·level⌉-th smallest of B values: a fresh draw from the same distribution
    falls at or below it with probability ≥ level (exchangeability; the conformal rank).  The
    interpolated ``np.quantile`` falls short at small B: at B = 10 and level 0.9 it sits
    between the 9th and 10th values, which a fresh draw stays under with probability ≈ 0.83.
    Below B = level / (1 − level) no rank reaches the level: the largest value then."""
    ordered = np.sort(np.asarray(values, dtype=float))
    if ordered.size == 0:
        raise ValueError("no values")
    rank = math.ceil((ordered.size + 1) * level - 1e-9)
    return float(ordered[min(rank, ordered.size) - 1])


class _Reference:
    """One average measured path, prepared for many Φ1 evaluations (E_Cart + E_Curv)."""

    def __init__(self, paths: Sequence[np.ndarray]) -> None:
        import shapely

        self.path = np.mean([np.asarray(p, dtype=float) for p in paths], axis=0)
        self.line = shapely.LineString(self.path)
        shapely.prepare(self.line)
        self.chord = signed_chord_distance(self.path)

    def phi(
        self, points: Any, chord: np.ndarray, near: tuple[np.ndarray, float] | None = None
    ) -> float:
        """Φ1 of the simulated path (its shapely points and signed chord distances).  ``near``:
        the points' distances to another reference and the largest vertex displacement M
        between the two paths (same samples): each distance then moves by at most M, so only
        the points within 2M of that largest distance can hold E_Cart's maximum."""
        import shapely

        if near is not None:
            d_other, shift = near
            points = points[d_other >= d_other.max() - 2.0 * shift - 1e-12]
        return self.phi_at(shapely.distance(points, self.line), chord)

    def phi_at(self, distances: np.ndarray, chord: np.ndarray) -> float:
        """Φ1 from the points' distances to this path (E_Cart their largest) and their chords."""
        return float(distances.max()) + float(np.abs(chord - self.chord).max())


@dataclasses.dataclass(frozen=True)
class ExcessNoise:
    """What the bootstrap leaves to score noise(α) (``EXCESS_RULE``): its seed, each used
    resample's index and lowest Φ_b, Φ* and the level.  Picklable, small."""

    seed: int
    resamples: tuple[tuple[int, float], ...]
    phi_star: float
    level: float
    gains: tuple[float, ...] = ()  # Φ_b(α*) − min Φ_b: S_b(α*), as the bootstrap measured it

    @property
    def at_optimum(self) -> float:
        """noise(α*): the bootstrap's own floor (``uncertainty["phi_floor"]``)."""
        return rank_quantile(self.gains, self.level) if self.gains else 0.0

    @classmethod
    def from_uncertainty(
        cls, uncertainty: Mapping[str, Any], phi_star: float
    ) -> ExcessNoise | None:
        """From an aggregated bootstrap report (``aggregate_bootstrap``), or None without one."""
        used = [
            r for r in uncertainty.get("resamples", [])
            if r.get("status") != "failed" and math.isfinite(float(r.get("phi", math.inf)))
        ]  # fmt: skip
        if len(used) < 2 or "seed" not in uncertainty:
            return None
        return cls(
            int(uncertainty["seed"]), tuple((int(r["index"]), float(r["phi"])) for r in used),
            float(phi_star), float(uncertainty.get("level", 0.9)),
            tuple(float(r["phi_gain"]) for r in used),
        )  # fmt: skip

    def scorer(self, conditions: Sequence[Condition]) -> Callable[[Sequence[np.ndarray]], float]:
        """noise(α) from α's simulated hand paths (time-normalised, one per condition in the
        order of ``conditions``, the fit's own).  Builds every resample's references once."""
        full = [_Reference(c.paths) for c in conditions]
        per_resample = []
        for k, phi_min in self.resamples:
            refs = [_Reference(c.paths) for c in resample_conditions(conditions, self.seed, k)]
            # how far each resample's mean path is from the full data's, vertex by vertex
            shifts = [
                float(np.hypot(*(r.path - f.path).T).max()) for r, f in zip(refs, full, strict=True)
            ]
            per_resample.append((phi_min, refs, shifts))

        def noise(hands: Sequence[np.ndarray]) -> float:
            import shapely

            if len(hands) != len(full):
                raise ValueError(f"{len(hands)} paths for {len(full)} conditions")
            pts = [shapely.points(np.asarray(h, dtype=float)) for h in hands]
            chords = [signed_chord_distance(h) for h in hands]

            # distances to the full data's references, which bound those to every resample's
            d_full = [shapely.distance(p, f.line) for p, f in zip(pts, full, strict=True)]
            each_full = zip(full, d_full, chords, strict=True)
            excess = float(np.mean([f.phi_at(d, c) for f, d, c in each_full])) - self.phi_star
            s = []
            for phi_min, refs, shifts in per_resample:
                each = zip(refs, pts, chords, d_full, shifts, strict=True)
                pb = float(np.mean([r.phi(p, c, (d, m)) for r, p, c, d, m in each]))
                s.append(pb - min(phi_min, pb) - excess)
            return max(0.0, rank_quantile(s, self.level))

        return noise
