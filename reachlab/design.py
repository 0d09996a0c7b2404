"""Experimental design: which recordings would identify a cost mix, before they are made.

Pure science (NumPy, SciPy, shapely and ``reachlab``'s OCP): no web, queue or database imports.

The question a lab asks is "with N trials, from which start postures (and durations) should we
record so that the IOC can tell these rival mixes apart?".  The answer here comes from the same
first-order model the fast IOC steps on (``reachlab.ioc.fast``): the exact derivative of the
optimal fingertip path with respect to the weights (``reachlab.ocp.path_jacobian``, one sparse
KKT factorisation per condition) and a noise model of the recorded paths.

**The statistical model.**  A trial recorded at condition c is the mix's optimal path h_c(α)
plus noise of standard deviation σ per coordinate; along the path the noise has K_c effective
independent samples (a path low-passed at f_c over T seconds has 2·f_c·T degrees of freedom per
coordinate, Nyquist–Shannon; measured from recordings, the participation ratio of the residuals'
covariance, ``Noise.from_conditions``).  Only the path's *normal* component carries information:
Φ1's E_Cart is the orthogonal distance to the recorded path, and the tangential component (the
timing along the path) is what onset/offset trimming and duration jitter blur most.  Beside the
noise, a *model-error floor* b: what separates the model's best prediction from a condition's
mean path however many trials are averaged (another arm, another transcription, the trimming;
measured from a pilot fit, ``Noise.from_fit``).  The mean of n trials is then off by
σ²/n + b² per sample: trials beyond σ²/b² at one condition add little, and distinct conditions
are what the data need.

**The criterion: A-optimality on the contributions, minimax over the rival hypotheses.**  Per
trial, condition c adds ``F_c = (K_c / n) Σ_k a_kᵀ a_k / σ²`` to the Fisher information of the
free weights (a_k: the path normal at sample k times dh_k/dα; one searched weight is fixed, the
paths being invariant to scaling α).  The IOC reports the mean contribution of each searched
cost over the design's conditions, s(α) = mean_c α_i C_ic / Σ_j α_j C_jc (costs C held at their
values, as ``reachlab.ioc.uncertainty.profile`` does), so by the delta method its covariance is
``G F⁻¹ Gᵀ`` with ``F = Σ_c n_c F_c`` and G = ds/dα.  The design minimises the sum of these
variances (A-optimality: the mean squared interval width, which is what a lab reads), and since
the truth is unknown, the *largest* of it over the rival mixes each taken as the truth.  D-
optimality (log det F) was not chosen: it is invariant to re-parametrisation, but a design that
shrinks the volume of the weights' ellipsoid can still leave one contribution wide, and the
contributions (not the weights, whose units differ by 10⁵) are the reported quantity.

**The check beside it: the rival gap.**  Per pair of rivals and condition, the squared
orthogonal distance between their optimal paths in noise units, ``λ_c = (K_c/n) Σ_k d_k² / σ²``
(the non-centrality of the likelihood-ratio test between the two fixed mixes, Atkinson & Fedorov's
T-criterion): √(n_c λ_c) below ~1 means n_c trials there cannot tell the rivals apart.  It does
not let the rival re-adjust its weights (the information criterion does), so it is reported, and
used for the figures, but does not choose the design.

**The recommended design** picks ``n_conditions`` candidates (starts at least ``SEPARATION_DEG``
apart, so that ``reachlab.ioc.group_by_posture`` keeps them apart) by greedy forward selection
with equal trials and one exchange pass, then spends the budget trial by trial where the
criterion falls most (at least ``min_trials`` each: the bootstrap resamples trials within a
condition).  The predicted interval widths are z · sd at ``level``; a first-order prediction:
``bench/design.py`` compares them with the bootstrap intervals of the IOC on recordings of the
second generator (``tests/othergen``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.stats import norm

from reachlab.arm import POSTURES, Subject, fingertip
from reachlab.costs import COST_NAMES, PAPER_RESCALING, weights_vector
from reachlab.errors import ParameterError

DEFAULT_NOISE_M = 0.002  # per coordinate, the marker noise a lab states (2 mm)
DEFAULT_CUTOFF_HZ = 10.0  # the motion analysis' low-pass (science.md §7)
SEPARATION_DEG = 25.0  # recommended starts this far apart (the grouping cuts at 20°)
RIDGE = 1e-9  # relative to the information's trace: keeps a single-condition F invertible
N_PATH = 200  # samples per path, as the IOC's


@dataclass(frozen=True)
class Candidate:
    """A condition a lab could record: a start posture (rad), a duration (s), the bar target
    (``end_point`` None) or a point."""

    name: str
    theta0: tuple[float, float]
    duration: float
    end_point: tuple[float, float] | None = None

    def to_dict(self, subject: Subject) -> dict[str, Any]:
        x, y = fingertip(subject, self.theta0[0], self.theta0[1])
        return {
            "name": self.name,
            "theta0_deg": [round(math.degrees(a), 3) for a in self.theta0],
            "duration_s": self.duration,
            "end_point": None if self.end_point is None else list(self.end_point),
            "start_fingertip_m": [float(x), float(y)],
        }


def paper_candidates(durations: Mapping[str, float] | None = None) -> list[Candidate]:
    """The paper's five postures with Table 2's durations (or ``durations`` by name)."""
    return [
        Candidate(
            p.name,
            (float(p.theta[0]), float(p.theta[1])),
            float((durations or {}).get(p.name, p.duration)),
        )
        for p in POSTURES.values()
    ]


def workspace_grid(
    subject: Subject,
    *,
    shoulder_deg: Sequence[float] = (-150, -120, -90, -60, -30, 0, 30),
    elbow_deg: Sequence[float] = (15, 45, 75, 105, 135),
    durations: Sequence[float] = (0.72,),
    min_distance_m: float = 0.15,
    min_forward_m: float = 0.1,
) -> list[Candidate]:
    """Start postures on a grid over the arm's workspace, each with every duration: those whose
    fingertip is at least ``min_distance_m`` short of the bar (a reach, not a touch), at least
    ``min_forward_m`` in front of the shoulder (a hand behind the trunk is no posture a lab
    would ask for) and inside the joint bounds (Text S1 Eq. 3).  Named ``G<θ1>_<θ2>[_<ms>]``."""
    out = []
    for t1 in shoulder_deg:
        for t2 in elbow_deg:
            if not (-180 <= t1 <= 180 and 0 <= t2 <= 180):
                raise ParameterError(f"start ({t1}°, {t2}°) is outside the joint bounds")
            th = (math.radians(t1), math.radians(t2))
            x, _ = fingertip(subject, th[0], th[1])
            if x > subject.bar_x - min_distance_m or x < min_forward_m:
                continue
            for d in durations:
                if not 0.1 <= d <= 5.0:
                    raise ParameterError(f"duration {d} s is outside 0.1-5 s")
                suffix = "" if len(durations) == 1 else f"_{round(1000 * d)}"
                out.append(Candidate(f"G{t1:g}_{t2:g}{suffix}", th, float(d)))
    if not out:
        raise ParameterError("no start of the grid lies short of the bar")
    return out


@dataclass(frozen=True)
class Noise:
    """Noise of a recorded path about its condition's optimal one: ``sd_m`` per coordinate,
    ``samples`` effective independent samples per path (None: 2 · cutoff · duration),
    ``floor_m`` the model-error floor per sample that averaging trials does not remove."""

    sd_m: float = DEFAULT_NOISE_M
    samples: float | None = None
    cutoff_hz: float = DEFAULT_CUTOFF_HZ
    source: str = "stated: 2 mm per coordinate, 2·f_c·T independent samples"
    floor_m: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.sd_m) and self.sd_m > 0):
            raise ParameterError(f"noise sd {self.sd_m} m is not a positive number")
        if self.samples is not None and not (math.isfinite(self.samples) and self.samples >= 1):
            raise ParameterError(f"effective samples {self.samples} is not >= 1")
        if not (math.isfinite(self.floor_m) and self.floor_m >= 0):
            raise ParameterError(f"model-error floor {self.floor_m} m is not >= 0")

    def trials_worth(self, n: int) -> float:
        """How many noise-only trials n trials at one condition are worth: n σ² / (σ² + n b²)."""
        return n * self.sd_m**2 / (self.sd_m**2 + n * self.floor_m**2)

    def samples_for(self, duration: float) -> float:
        if self.samples is not None:
            return float(self.samples)
        return max(1.0, 2.0 * self.cutoff_hz * duration)

    @classmethod
    def from_conditions(cls, conditions: Sequence[Any]) -> Noise:
        """Measured from recordings (``reachlab.ioc.Condition``s, ≥ 2 trials in some): σ is the
        RMS orthogonal distance of each trial's path from its condition's mean path (× √(n/(n−1))
        per condition, the mean being estimated); K the participation ratio (Σλ)²/Σλ² of the
        residuals' pooled covariance over the path's normal components (at most the number of
        residual paths)."""
        import shapely

        resid, sq, dof = [], 0.0, 0
        for c in conditions:
            paths = [np.asarray(p, dtype=float) for p in c.paths]
            if len(paths) < 2:
                continue
            mean = np.mean(paths, axis=0)
            normal = _normals(mean)
            line = shapely.LineString(mean)
            for p in paths:
                d = shapely.distance(shapely.points(p), line)
                sq += float(np.sum(d**2))
                resid.append(np.einsum("ka,ka->k", p - mean, normal))
            dof += (len(paths) - 1) * len(mean)
        if dof == 0:
            raise ParameterError("measuring the noise needs a condition with at least 2 trials")
        sd = math.sqrt(sq / dof)
        r = np.array(resid)
        lam = np.linalg.eigvalsh(r.T @ r)
        k = float(lam.sum() ** 2 / max(float(np.sum(lam**2)), 1e-300))
        n = sum(len(c.paths) for c in conditions)
        return cls(
            sd_m=sd,
            samples=k,
            source=f"measured: residuals of {n} trials in {len(conditions)} conditions",
        )

    @classmethod
    def from_fit(cls, conditions: Sequence[Any], predicted: Mapping[str, np.ndarray]) -> Noise:
        """``from_conditions`` plus the model-error floor of a pilot fit: ``predicted`` holds
        each condition's prediction at the fitted weights (measured as its recordings, e.g.
        ``reachlab.ioc.measured.predict``); b² = mean over conditions of the squared RMS
        orthogonal distance of the mean path from the prediction, less σ²/n (≥ 0)."""
        import shapely

        base = cls.from_conditions(conditions)
        excess = []
        for c in conditions:
            if c.name not in predicted:
                continue
            mean = np.mean([np.asarray(p, dtype=float) for p in c.paths], axis=0)
            d = shapely.distance(shapely.points(mean), shapely.LineString(predicted[c.name]))
            excess.append(float(np.mean(d**2)) - base.sd_m**2 / len(c.paths))
        if not excess:
            raise ParameterError("the pilot fit predicts none of the conditions")
        floor = math.sqrt(max(0.0, float(np.mean(excess))))
        source = f"{base.source}; model-error floor from a fit of {len(excess)} conditions"
        return dataclasses.replace(base, floor_m=floor, source=source)

    def to_dict(self) -> dict[str, Any]:
        return {
            "sd_m": self.sd_m,
            "samples": self.samples,
            "cutoff_hz": self.cutoff_hz,
            "floor_m": self.floor_m,
            "source": self.source,
        }


def _normals(path: np.ndarray) -> np.ndarray:
    """Unit normals (n, 2) of a path from its tangent (central differences; at rest ends the
    neighbouring direction)."""
    tan = np.gradient(np.asarray(path, dtype=float), axis=0)
    norm_ = np.linalg.norm(tan, axis=1)
    good = norm_ > 1e-12 * max(float(norm_.max()), 1e-300)
    if not good.any():
        raise ParameterError("a path without movement has no normal")
    idx = np.flatnonzero(good)
    nearest = idx[np.clip(np.searchsorted(idx, np.arange(len(path))), 0, len(idx) - 1)]
    tan = tan[nearest] / norm_[nearest][:, None]
    return np.column_stack([-tan[:, 1], tan[:, 0]])


# ---------------------------------------------------------------------------------------------
# the per-condition quantities


@dataclass
class Prediction:
    """One mix at one candidate: its optimal path, costs, and d(path normal)/d(free weights)."""

    converged: bool
    status: str
    path: np.ndarray  # (N_PATH, 2) time-normalised over [0, T]
    costs: np.ndarray  # (8,)
    normal_jacobian: np.ndarray | None  # (N_PATH, n_free): n_kᵀ dh_k/dα_free


def _floored(alpha: np.ndarray, searched: Sequence[int]) -> np.ndarray:
    """Zero searched weights raised to 1e-9 of the largest (scaled): the NLP instance with every
    searched cost active, as the IOC's inner solves (``InnerEvaluator._floored``)."""
    out = alpha.copy()
    r = PAPER_RESCALING.astype(float)
    top = float(np.max(alpha / r))
    for i in searched:
        if out[i] <= 0:
            out[i] = 1e-9 * r[i] * top
    return out


def predict(
    solver: Any,
    alpha: np.ndarray,
    subject: Subject,
    cand: Candidate,
    searched: Sequence[int],
    free: Sequence[int],
    *,
    sensitivity: bool = True,
    warm: Any = None,
) -> tuple[Prediction, Any]:
    """Solve the mix at the candidate and differentiate its path (``path_jacobian``)."""
    from reachlab.ocp import path_jacobian

    a = _floored(np.asarray(alpha, dtype=float), searched)
    theta0 = np.asarray(cand.theta0, dtype=float)
    sol = solver.solve(a, subject, theta0, cand.duration, end_point=cand.end_point, warm_start=warm)
    times = np.linspace(0.0, cand.duration, N_PATH)
    if not sol.converged:
        return Prediction(
            False,
            str(sol.status),
            np.full((N_PATH, 2), np.nan),
            np.asarray(sol.costs, dtype=float),
            None,
        ), None
    from reachlab.ocp import angles_at

    th = angles_at(solver, sol, cand.duration, times)
    path = np.column_stack(fingertip(subject, th[:, 0], th[:, 1]))
    jac = None
    if sensitivity:
        full = path_jacobian(
            solver, sol, subject, theta0, cand.duration, cand.end_point, times=times
        )
        jac = np.einsum("ka,kai->ki", _normals(path), full[:, :, list(free)])
    return Prediction(True, str(sol.status), path, np.asarray(sol.costs, dtype=float), jac), sol


def information(pred: Prediction, noise: Noise, duration: float) -> np.ndarray:
    """Fisher information of the free weights from one trial, (n_free, n_free)."""
    a = pred.normal_jacobian
    k = noise.samples_for(duration)
    return (k / len(a)) * (a.T @ a) / noise.sd_m**2


def rival_gap(path_a: np.ndarray, path_b: np.ndarray, noise: Noise, duration: float) -> dict:
    """How far apart two rivals' paths are: the RMS and largest orthogonal distance (m, the
    mean of both directions) and λ = (K/n) Σ d² / σ², the per-trial non-centrality."""
    import shapely

    d_ab = shapely.distance(shapely.points(path_a), shapely.LineString(path_b))
    d_ba = shapely.distance(shapely.points(path_b), shapely.LineString(path_a))
    sq = 0.5 * (np.mean(d_ab**2) + np.mean(d_ba**2))
    lam = noise.samples_for(duration) * sq / noise.sd_m**2
    return {
        "rms_m": float(math.sqrt(sq)),
        "max_m": float(max(d_ab.max(), d_ba.max())),
        "lambda_per_trial": float(lam),
        "sds_apart_per_trial": float(math.sqrt(lam)),
    }


# ---------------------------------------------------------------------------------------------
# the criterion


@dataclass
class Hypothesis:
    """One rival taken as the truth: its weights, which are free, and per candidate its
    per-trial information and costs."""

    name: str
    alpha: np.ndarray
    fixed: int
    free: list[int]
    info: dict[str, np.ndarray] = field(default_factory=dict)
    costs: dict[str, np.ndarray] = field(default_factory=dict)
    reference: list[str] = field(default_factory=list)  # where the contributions are taken
    noise: Noise = field(default_factory=Noise)


def share_gradient(h: Hypothesis, names: Sequence[str], searched: Sequence[int]) -> np.ndarray:
    """d(mean contribution of each searched cost over ``names``)/d α_free, (n_searched, n_free),
    the costs held at their values."""
    g = np.zeros((len(searched), len(h.free)))
    for c in names:
        cost = h.costs[c]
        total = float(np.dot(h.alpha, cost))
        for r, i in enumerate(searched):
            for col, m in enumerate(h.free):
                own = cost[i] / total if i == m else 0.0
                g[r, col] += own - h.alpha[i] * cost[i] * cost[m] / total**2
    return g / len(names)


def share_covariance(
    h: Hypothesis, allocation: Mapping[str, int], searched: Sequence[int]
) -> np.ndarray:
    """Delta-method covariance of the searched costs' mean contributions at the hypothesis'
    reference conditions (else at the design's own) for a design (condition name → trials)."""
    names = [c for c, n in allocation.items() if n > 0]
    f = sum(h.noise.trials_worth(n) * h.info[c] for c, n in allocation.items() if n > 0)
    p = len(h.free)
    f = np.asarray(f, dtype=float) + RIDGE * max(float(np.trace(f)) / p, 1e-300) * np.eye(p)
    g = share_gradient(h, h.reference or names, searched)
    return g @ np.linalg.solve(f, g.T)


def criterion(
    hyps: Sequence[Hypothesis], allocation: Mapping[str, int], searched: Sequence[int]
) -> float:
    """The design's worst (over hypotheses) sum of the contributions' variances."""
    worst = 0.0
    for h in hyps:
        if any(c not in h.info for c, n in allocation.items() if n > 0):
            return math.inf  # a hypothesis whose OCP failed there: that design is not assessable
        worst = max(worst, float(np.trace(share_covariance(h, allocation, searched))))
    return worst


def _separated(cands: Mapping[str, Candidate], chosen: Sequence[str], new: str) -> bool:
    t = np.degrees(cands[new].theta0)
    return all(np.linalg.norm(np.degrees(cands[c].theta0) - t) >= SEPARATION_DEG for c in chosen)


def choose(
    hyps: Sequence[Hypothesis],
    cands: Mapping[str, Candidate],
    searched: Sequence[int],
    budget: int,
    n_conditions: int,
    min_trials: int,
) -> dict[str, int]:
    """Greedy forward selection of ``n_conditions`` starts with equal trials, one exchange pass,
    then the budget's allocation trial by trial (module docstring)."""
    usable = [c for c in cands if all(c in h.info for h in hyps)]
    if len(usable) < n_conditions:
        raise ParameterError(
            f"only {len(usable)} candidate(s) converged for every rival; {n_conditions} needed"
        )

    def equal(names: Sequence[str]) -> float:
        return criterion(hyps, {c: max(1, budget // len(names)) for c in names}, searched)

    chosen: list[str] = []
    while len(chosen) < n_conditions:
        options = [c for c in usable if c not in chosen and _separated(cands, chosen, c)]
        if not options:
            break
        chosen.append(min(options, key=lambda c: equal([*chosen, c])))
    best = equal(chosen)
    for k in range(len(chosen)):  # one exchange pass
        for c in usable:
            if c in chosen:
                continue
            trial = [*chosen[:k], c, *chosen[k + 1 :]]
            if not _separated(cands, [x for x in trial if x != c], c):
                continue
            value = equal(trial)
            if value < best:
                best, chosen = value, trial
    alloc = {c: min_trials for c in chosen}
    for _ in range(budget - min_trials * len(chosen)):
        step = min(chosen, key=lambda c: criterion(hyps, {**alloc, c: alloc[c] + 1}, searched))
        alloc[step] += 1
    return alloc


# ---------------------------------------------------------------------------------------------
# the whole analysis


def _mixes(rivals: Mapping[str, Any]) -> dict[str, np.ndarray]:
    if len(rivals) < 1:
        raise ParameterError("give a hypothesised mix or a set of rival mixes")
    out = {}
    for name, value in rivals.items():
        out[str(name)] = (
            weights_vector(model=value) if isinstance(value, str) else weights_vector(weights=value)
        )
    return out


def _fixed_of(alpha: np.ndarray, searched: Sequence[int]) -> int:
    """The searched cost held fixed for a hypothesis: its largest contributor in scaled units
    (a weight at zero cannot be fixed: the scale invariance needs a positive one)."""
    r = PAPER_RESCALING.astype(float)
    return max(searched, key=lambda i: alpha[i] / r[i])


def design(
    rivals: Mapping[str, Any],
    subject: Subject,
    candidates: Sequence[Candidate],
    *,
    budget: int = 15,
    n_conditions: int = 5,
    min_trials: int = 3,
    noise: Noise | None = None,
    costs: Sequence[str] | None = None,
    level: float = 0.9,
    compare: Sequence[Candidate] | None = None,
    reference: Sequence[Candidate] | None = None,
    nodes: int | None = None,
    energy: str = "smooth",
    max_wall_time: float | None = None,
    progress: Callable[[dict], None] | None = None,
) -> dict[str, Any]:
    """Rank ``candidates`` by how much they tell the ``rivals`` (name → model name or weights)
    apart, and recommend ``n_conditions`` of them with ``budget`` trials (module docstring).

    ``costs``: the costs the IOC will search (default: every cost some rival uses); ``noise``:
    default 2 mm per coordinate (``Noise``; ``Noise.from_conditions`` measures it from a study's
    recordings); ``compare``: another design to predict alongside with the same budget split
    evenly (default the paper's five postures, for the bar target); ``reference``: where the
    contributions whose intervals are predicted are taken (default the paper's five postures for
    the bar, else every candidate), the same for every design: averaging in a condition whose
    contributions hardly move with the weights would shrink the variance of a design's *own*
    mean without any information.  Returns a JSON-ready report:
    ``ranking``, ``recommended``, ``compared``, ``figures`` (Plotly JSON)."""
    from reachlab.ocp import get_solver

    mixes = _mixes(rivals)
    noise = noise or Noise()
    if budget < 1 or n_conditions < 1 or min_trials < 1:
        raise ParameterError("budget, n_conditions and min_trials must be >= 1")
    if min_trials * n_conditions > budget:
        raise ParameterError(
            f"a budget of {budget} trials cannot give {n_conditions} conditions "
            f"{min_trials} trials each"
        )
    if not 0 < level < 1:
        raise ParameterError(f"level must be in (0, 1), not {level}")
    if costs is None:
        searched = sorted({i for a in mixes.values() for i in np.flatnonzero(a > 0)})
    else:
        unknown = [c for c in costs if c not in COST_NAMES]
        if unknown:
            raise ParameterError(f"unknown cost(s) {unknown}; expected among {COST_NAMES}")
        searched = sorted({COST_NAMES.index(c) for c in costs})
        outside = [n for n, a in mixes.items() if np.any(np.delete(a, searched) > 0)]
        if outside:
            raise ParameterError(f"rival(s) {outside} use costs outside the searched ones")
    if len(searched) < 2:
        raise ParameterError("a design needs at least two searched costs (one is fixed)")
    cands = {c.name: c for c in candidates}
    if len(cands) != len(candidates):
        raise ParameterError("candidate names must be unique")
    if compare is None:
        compare = paper_candidates() if all(c.end_point is None for c in candidates) else []
    for c in compare:
        cands.setdefault(c.name, c)
    if reference is None:
        reference = paper_candidates() if all(c.end_point is None for c in candidates) else []
    reference = list(reference) or list(candidates)
    for c in reference:
        cands.setdefault(c.name, c)
    target = "point" if any(c.end_point is not None for c in cands.values()) else "bar"
    if target == "point" and any(c.end_point is None for c in cands.values()):
        raise ParameterError("mix bar and point candidates in separate designs")
    solver = get_solver(target, nodes, energy, max_wall_time=max_wall_time)

    hyps, paths, failed = [], {}, []
    total, done = len(mixes) * len(cands), 0
    for name, alpha in mixes.items():
        fixed = _fixed_of(alpha, searched)
        h = Hypothesis(name, alpha, fixed, [i for i in searched if i != fixed])
        h.reference = [c.name for c in reference]
        h.noise = noise
        warm = None
        for c in cands.values():
            if progress is not None:
                progress({"fraction": done / total, "message": f"{name} from {c.name}"})
            done += 1
            pred, sol = predict(solver, alpha, subject, c, searched, h.free, warm=warm)
            if not pred.converged:
                failed.append({"rival": name, "condition": c.name, "status": pred.status})
                continue
            warm = sol
            h.info[c.name] = information(pred, noise, c.duration)
            h.costs[c.name] = pred.costs
            paths[(name, c.name)] = pred.path
        missing = [c for c in h.reference if c not in h.info]
        if missing:
            raise ParameterError(
                f"the OCP of rival {name} did not converge at reference condition(s) {missing}"
            )
        hyps.append(h)

    z = float(norm.ppf(0.5 + level / 2))
    names = list(mixes)
    pairs = [(a, b) for i, a in enumerate(names) for b in names[i + 1 :]]
    rows = []
    for c in candidates:
        row = c.to_dict(subject)
        ok = all(c.name in h.info for h in hyps)
        row["converged"] = ok
        if ok:
            var = max(
                float(np.trace(share_covariance(h, {c.name: budget}, searched))) for h in hyps
            )
            row["predicted_rms_width_if_all_here"] = 2 * z * math.sqrt(var / len(searched))
            row["gaps"] = {
                f"{a} vs {b}": rival_gap(paths[(a, c.name)], paths[(b, c.name)], noise, c.duration)
                for a, b in pairs
            }
        rows.append(row)
    ranked = sorted(
        (r for r in rows if r["converged"]), key=lambda r: r["predicted_rms_width_if_all_here"]
    )
    for k, r in enumerate(ranked):
        r["rank"] = k + 1
    alloc = choose(
        hyps, {c.name: c for c in candidates}, searched, budget, n_conditions, min_trials
    )
    report_design = _design_report(hyps, alloc, searched, z, pairs, paths, noise, cands, subject)
    compared = None
    if compare:
        even = {c.name: 0 for c in compare}
        for k in range(budget):
            even[compare[k % len(compare)].name] += 1
        compared = _design_report(hyps, even, searched, z, pairs, paths, noise, cands, subject)
    report = {
        "rivals": {n: dict(zip(COST_NAMES, a.tolist(), strict=True)) for n, a in mixes.items()},
        "searched": [COST_NAMES[i] for i in searched],
        "fixed": {h.name: COST_NAMES[h.fixed] for h in hyps},
        "subject": {
            "mass_kg": subject.mass,
            "height_m": subject.height,
            "l1": subject.l1,
            "l2": subject.l2,
        },
        "target": target,
        "noise": noise.to_dict(),
        "budget": budget,
        "level": level,
        "criterion": "A-optimality on the searched costs' mean contributions at the reference "
        "conditions, worst over the rivals taken as truth (delta method on the path "
        "sensitivities' Fisher information)",
        "reference": [c.name for c in reference],
        "ranking": ranked + [r for r in rows if not r["converged"]],
        "recommended": report_design,
        "compared": compared,
        "failed_solves": failed,
    }
    report["figures"] = figures(report, subject, paths, names)
    return report


def _design_report(
    hyps: Sequence[Hypothesis],
    alloc: Mapping[str, int],
    searched: Sequence[int],
    z: float,
    pairs: Sequence[tuple[str, str]],
    paths: Mapping[tuple[str, str], np.ndarray],
    noise: Noise,
    cands: Mapping[str, Candidate],
    subject: Subject,
) -> dict[str, Any]:
    """A design's conditions and trials, its criterion, the predicted interval widths under
    each rival as truth and the rivals' separation in noise sds over all its trials."""
    names = [c for c, n in alloc.items() if n > 0]
    out: dict[str, Any] = {
        "conditions": [{**cands[c].to_dict(subject), "trials": alloc[c]} for c in names],
        "trials": int(sum(alloc.values())),
        "criterion": criterion(hyps, alloc, searched),
    }
    widths = {}
    for h in hyps:
        if any(c not in h.info for c in names):
            widths[h.name] = None
            continue
        sd = np.sqrt(np.clip(np.diag(share_covariance(h, alloc, searched)), 0, None))
        share = np.mean(
            [h.alpha * h.costs[c] / float(np.dot(h.alpha, h.costs[c])) for c in h.reference],
            axis=0,
        )
        widths[h.name] = {
            COST_NAMES[i]: {
                "share": float(share[i]),
                "sd": float(sd[r]),
                "predicted_width": float(2 * z * sd[r]),
            }
            for r, i in enumerate(searched)
        }
    out["predicted"] = widths
    gaps = {}
    for a, b in pairs:
        lam = sum(
            noise.trials_worth(alloc[c])
            * rival_gap(paths[(a, c)], paths[(b, c)], noise, cands[c].duration)["lambda_per_trial"]
            for c in names
            if (a, c) in paths and (b, c) in paths
        )
        gaps[f"{a} vs {b}"] = {"sds_apart": float(math.sqrt(lam))}
    out["rival_separation"] = gaps
    return out


# ---------------------------------------------------------------------------------------------
# figures (Plotly JSON: the dashboard and ``reachlab design --figures`` draw them as they are)


def figures(
    report: Mapping[str, Any],
    subject: Subject,
    paths: Mapping[tuple[str, str], np.ndarray],
    rivals: Sequence[str],
) -> dict[str, Any]:
    """``workspace``: the candidate starts' fingertips coloured by the predicted interval width
    if the whole budget were recorded there (the recommended and compared starts marked, the
    bar drawn); ``paths``: the rivals' predicted paths from the best and the worst candidate."""
    ranked = [r for r in report["ranking"] if r["converged"]]
    bar = {
        "x": [subject.bar_x] * 2,
        "y": [-subject.bar_reach, subject.bar_reach],
        "mode": "lines",
        "name": "bar",
        "line": {"color": "black", "width": 3},
    }
    width_pp = [100 * r["predicted_rms_width_if_all_here"] for r in ranked]
    traces: list[dict[str, Any]] = [
        bar,
        {
            "x": [r["start_fingertip_m"][0] for r in ranked],
            "y": [r["start_fingertip_m"][1] for r in ranked],
            "text": [f"{r['name']} (rank {r['rank']})" for r in ranked],
            "mode": "markers",
            "name": "candidate starts",
            "marker": {
                "size": 12,
                "color": width_pp,
                "colorscale": "Viridis",
                "reversescale": True,
                "showscale": True,
                "colorbar": {"title": {"text": "RMS interval<br>width (pp)"}},
            },
        },
    ]
    for key, symbol in (("recommended", "circle-open"), ("compared", "x-thin-open")):
        d = report.get(key)
        if d:
            traces.append(
                {
                    "x": [c["start_fingertip_m"][0] for c in d["conditions"]],
                    "y": [c["start_fingertip_m"][1] for c in d["conditions"]],
                    "text": [f"{c['name']}: {c['trials']} trials" for c in d["conditions"]],
                    "mode": "markers",
                    "name": key,
                    "marker": {
                        "size": 20,
                        "symbol": symbol,
                        "line": {"width": 2},
                        "color": "crimson" if key == "recommended" else "grey",
                    },
                }
            )
    layout = {
        "title": {"text": "Candidate starts by information"},
        "xaxis": {"title": {"text": "x (m)"}},
        "yaxis": {"title": {"text": "y (m)"}, "scaleanchor": "x"},
    }
    out: dict[str, Any] = {"workspace": {"data": traces, "layout": layout}}
    if ranked:
        best, worst = ranked[0]["name"], ranked[-1]["name"]
        lines: list[dict[str, Any]] = [bar]
        for cond, dash in ((best, "solid"), (worst, "dot")):
            for rival in rivals:
                p = paths.get((rival, cond))
                if p is None:
                    continue
                lines.append(
                    {
                        "x": p[::4, 0].round(5).tolist(),
                        "y": p[::4, 1].round(5).tolist(),
                        "mode": "lines",
                        "name": f"{rival} from {cond}",
                        "line": {"dash": dash},
                    }
                )
        out["paths"] = {
            "data": lines,
            "layout": {
                "title": {"text": f"Rivals' predicted paths: best ({best}) and worst ({worst})"},
                "xaxis": {"title": {"text": "x (m)"}},
                "yaxis": {"title": {"text": "y (m)"}, "scaleanchor": "x"},
            },
        }
    return out
