"""``design``: the whole analysis, candidates ranked and a design recommended
(``reachlab.design``).  Science only: no web, queue or database imports."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from scipy.stats import norm

from reachlab.arm import Subject
from reachlab.costs import COST_NAMES, PAPER_RESCALING, weights_vector
from reachlab.design.criterion import Hypothesis, choose, criterion, share_covariance
from reachlab.design.figures import figures
from reachlab.design.model import (
    Candidate,
    Noise,
    information,
    paper_candidates,
    predict,
    rival_gap,
)
from reachlab.errors import ParameterError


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
