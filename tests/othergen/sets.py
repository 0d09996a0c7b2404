"""Sets of recordings with known cost mixes, their ``truth.json``, and weights for target
contributions.  Planning dominates, so every solved plan is cached on disk by its arguments.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
import time
from collections.abc import Mapping, Sequence
from functools import lru_cache
from pathlib import Path

import numpy as np
from scipy.optimize import brentq, least_squares

from .model import COSTS, POSTURES, Arm
from .ocp import Plan, Planner
from .recordings import FORMATS, UP, Placement, record, write

STAGES = 60
GRADING = 0.9  # end stages 0.1 T/N, middle ones 1.9 T/N (``ocp.stage_times``)
VERSION = 2  # bump when the transcription changes: old cached plans are then ignored
JITTER_DEG = 3.0  # rest posture: uniform ± this per joint around the nominal
DURATION_SPREAD = 0.05  # planned duration: Table 2's mean × U(1 − 5 %, 1 + 5 %)


def cache_dir() -> Path:
    root = os.environ.get("OTHERGEN_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "reachlab-othergen"
    )
    path = Path(root)
    path.mkdir(parents=True, exist_ok=True)
    return path


@lru_cache(maxsize=8)
def planner(
    mass: float, height: float, energy: bool, stages: int = STAGES, grading: float = GRADING
) -> Planner:
    return Planner(Arm(mass, height), stages, energy=energy, grading=grading)


def _key(*parts: object) -> str:
    text = json.dumps([VERSION, *parts], sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def plan(
    mix: Mapping[str, float],
    theta0: Sequence[float],
    duration: float,
    subject: tuple[float, float] = (70.0, 1.76),
    *,
    stages: int = STAGES,
    grading: float = GRADING,
    guess: Plan | None = None,
) -> Plan:
    """A converged plan of ``mix`` (SI weights) from rest at ``theta0`` (rad) over ``duration``;
    cached.  Warm-started from ``guess`` or else from the angle-acceleration solution."""
    mix = {k: float(v) for k, v in mix.items() if v}
    theta0 = [round(float(a), 12) for a in theta0]
    duration = round(float(duration), 12)
    key = _key(subject, mix, theta0, duration, stages, grading)
    path = cache_dir() / f"plan-{key}.json"
    if path.exists():
        return Plan.from_dict(json.loads(path.read_text()))
    energy = mix.get("energy", 0.0) > 0
    solver = planner(*subject, energy, stages, grading)
    result = None
    if guess is not None:
        result = solver.solve(mix, np.array(theta0), duration, guess=(guess.x, guess.u))
    if result is None or not result.converged:
        pure_aa = mix == {"angle_acceleration": 1.0}
        start = (
            None
            if pure_aa
            else plan(
                {"angle_acceleration": 1.0},
                theta0,
                duration,
                subject,
                stages=stages,
                grading=grading,
            )
        )
        result = solver.solve(
            mix, np.array(theta0), duration, guess=None if start is None else (start.x, start.u)
        )
    if not result.converged:
        raise RuntimeError(
            f"the plan of {mix} from θ0 = {np.degrees(theta0).round(2).tolist()}° over "
            f"{duration:.3f} s did not converge ({result.status})"
        )
    tmp = path.with_suffix(f".{os.getpid()}.tmp")
    tmp.write_text(json.dumps(result.to_dict()))
    tmp.replace(path)
    return result


def nominal(posture: str) -> tuple[np.ndarray, float]:
    angles, duration = POSTURES[posture]
    return np.radians(angles), duration


def mean_contributions(
    mix: Mapping[str, float],
    postures: Sequence[str] = tuple(POSTURES),
    subject: tuple[float, float] = (70.0, 1.76),
) -> dict[str, float]:
    """Contributions αi Ci / Σ αj Cj averaged over the postures' nominal plans."""
    per = [plan(mix, *nominal(p), subject).contributions for p in postures]
    return {k: float(np.mean([c[k] for c in per])) for k in COSTS}


def weights_for_contributions(
    target: Mapping[str, float],
    postures: Sequence[str] = tuple(POSTURES),
    subject: tuple[float, float] = (70.0, 1.76),
    *,
    tol: float = 0.005,
) -> dict[str, float]:
    """SI weights whose mean contributions over ``postures`` are ``target`` (fractions summing
    to 1 over two or more costs).  The first cost's weight is fixed at 1; the others' log-weights
    are found by a root-find over this package's own OCP (brentq for two costs, a
    least-squares solve for more)."""
    names = [k for k, v in target.items() if v > 0]
    if set(names) - set(COSTS):
        raise ValueError(f"unknown cost(s) {sorted(set(names) - set(COSTS))}")
    goal = np.array([float(target[k]) for k in names])
    if abs(goal.sum() - 1) > 1e-6:
        raise ValueError("target contributions must sum to 1")
    if len(names) == 1:
        return {names[0]: 1.0}
    # scale guess: unit contributions with each cost's value on the angle-acceleration plans
    base = [plan({"angle_acceleration": 1.0}, *nominal(p), subject).costs for p in postures]
    typical = {k: float(np.mean([b[k] for b in base])) for k in names}
    z0 = np.array(
        [np.log(goal[i] / goal[0] * typical[names[0]] / typical[k]) for i, k in enumerate(names)][
            1:
        ]
    )

    def weights(z: np.ndarray) -> dict[str, float]:
        w = {names[0]: 1.0}
        w.update({k: float(np.exp(z[i])) for i, k in enumerate(names[1:])})
        return w

    def residual(z: np.ndarray) -> np.ndarray:
        c = mean_contributions(weights(np.atleast_1d(z)), postures, subject)
        return np.array([c[k] for k in names[1:]]) - goal[1:]

    if len(names) == 2:
        lo, hi = z0[0] - 1.0, z0[0] + 1.0
        for _ in range(8):  # widen until the bracket holds a sign change
            if residual(np.array([lo]))[0] < 0 < residual(np.array([hi]))[0]:
                break
            lo, hi = lo - 1.5, hi + 1.5
        z = np.array(
            [brentq(lambda s: residual(np.array([s]))[0], lo, hi, xtol=1e-3, rtol=1e-4, maxiter=30)]
        )
    else:
        # contributions move by ~0.1–0.2 per unit of log-weight: steps of 0.05 are well resolved
        sol = least_squares(residual, z0, diff_step=0.05, xtol=1e-4, ftol=1e-6, max_nfev=40)
        z = sol.x
    w = weights(z)
    achieved = residual(z)
    if np.abs(achieved).max() > tol:
        raise RuntimeError(f"weights {w} give contributions off the target by {achieved}")
    return w


def make_set(
    out_dir: str | Path,
    mix: Mapping[str, float],
    *,
    subject: tuple[float, float] = (70.0, 1.76),
    postures: Sequence[str] = ("P1", "P2", "P3", "P4", "P5"),
    trials: int = 5,
    fmt: str = "trc",
    noise_mm: float = 2.0,
    rate_hz: float | None = None,
    seed: int = 0,
    starts: Mapping[str, tuple[tuple[float, float], float]] | None = None,
    trials_per: Mapping[str, int] | None = None,
    drift: bool = True,
    jitter: bool = True,
) -> Path:
    """Write one subject's set: ``postures`` × ``trials`` recordings of ``mix`` (SI weights) in
    ``fmt`` (trc, csv, vicon) and ``truth.json``.  Written to a temporary folder first and
    moved into place whole, so a failure leaves no half-written set.  Returns ``out_dir``.

    ``starts``: other conditions than Table 2's, name → ((θ1, θ2) degrees, mean duration s),
    recorded in place of ``postures`` (with the same jitter); ``trials_per``: trials of a
    condition when not ``trials`` (an experimental design's allocation).  ``drift`` and
    ``jitter`` False leave out the soft-tissue drift and the trials' spread of rest posture and
    duration (every trial then the nominal plan), with the same random draws otherwise: what
    each part of the recording model does to a fit."""
    if fmt not in FORMATS:
        raise ValueError(f"fmt must be one of {', '.join(FORMATS)}, not {fmt!r}")
    unknown = set(mix) - set(COSTS)
    if unknown or not any(v > 0 for v in mix.values()):
        raise ValueError(f"a mix names costs among {', '.join(COSTS)} with a positive weight")
    if starts is not None:
        postures = tuple(starts)
    elif set(postures) - set(POSTURES):
        raise ValueError(f"postures are among {', '.join(POSTURES)}")
    started = time.perf_counter()
    out_dir = Path(out_dir)
    rng = np.random.default_rng([seed, 0])
    rate = float(rate_hz) if rate_hz else float(rng.choice([100.0, 120.0, 150.0, 200.0]))
    placement = Placement.random(rng)
    truth_trials, per_posture = [], {}
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}-", dir=out_dir.parent))
    try:
        for pi, posture in enumerate(postures):
            if starts is not None:
                theta_nom, dur_nom = np.radians(starts[posture][0]), float(starts[posture][1])
            else:
                theta_nom, dur_nom = nominal(posture)
            centre = plan(mix, theta_nom, dur_nom, subject)
            contribs = []
            n_trials = trials if trials_per is None else int(trials_per.get(posture, trials))
            for j in range(n_trials):
                trng = np.random.default_rng([seed, 1, pi, j])
                spread = float(jitter)
                d_theta = np.radians(trng.uniform(-JITTER_DEG, JITTER_DEG, size=2))
                theta0 = theta_nom + spread * d_theta
                duration = dur_nom * (1 + spread * trng.uniform(-DURATION_SPREAD, DURATION_SPREAD))
                p = plan(mix, theta0, duration, subject, guess=centre)
                rec = record(p, fmt, trng, placement, rate=rate, noise_mm=noise_mm, drift=drift)
                name = f"{posture}_trial{j + 1:02d}{FORMATS[fmt]}"
                write(rec, work / name, fmt)
                contribs.append(p.contributions)
                truth_trials.append(
                    {
                        "file": name,
                        "posture": posture,
                        "planned_duration_s": p.duration,
                        "rest_posture_deg": np.degrees(p.theta0).tolist(),
                        "onset_s": rec.onset,
                        "offset_s": rec.offset,
                        "end_point_m": p.end_point().tolist(),
                        "costs": p.costs,
                        "contributions": p.contributions,
                        "gaps": rec.gaps,
                    }
                )
            per_posture[posture] = {k: float(np.mean([c[k] for c in contribs])) for k in COSTS}
        truth = {
            "generator": "tests.othergen (multiple shooting, RK4, "
            f"{STAGES} stages graded {GRADING} towards the ends; not reachlab's OCP)",
            "mix": {k: float(v) for k, v in mix.items() if v},
            "subject": {"mass_kg": subject[0], "height_m": subject[1]},
            "format": fmt,
            "up": UP[fmt],
            "rate_hz": rate,
            "noise_mm": noise_mm,
            "drift": drift,
            "jitter": jitter,
            "seed": seed,
            "placement": {
                "shoulder_z_up_m": placement.shoulder.tolist(),
                "heading_deg": float(np.degrees(placement.heading)),
            },
            "mean_contributions": {
                k: float(np.mean([per_posture[p][k] for p in postures])) for k in COSTS
            },
            "per_posture": per_posture,
            "trials": truth_trials,
            "seconds": time.perf_counter() - started,
        }
        (work / "truth.json").write_text(json.dumps(truth, indent=1))
        if out_dir.exists():
            shutil.rmtree(out_dir)
        work.replace(out_dir)
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise
    return out_dir
