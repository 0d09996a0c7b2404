"""The paper's model comparison on a population like the paper's (Berret et al. 2011, Figs. 9-10).

A seeded population of participants is drawn from what the paper reports about its own
(``reachlab/data/paper_population.json``: anthropometry, start postures, durations, bar), every
model is solved for every participant and posture, and the paper's statistics are computed as it
computes them: per model and posture the mean over participants, then d = Σ (p_sim − p_meas)²
and r across the five postures against the experimental means the paper quotes. ``claims``
compares each of the paper's claims with what comes out, with the measured cause of each
disagreement. Pure library code: no web, queue or database imports.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from importlib import resources
from typing import Any

import numpy as np

from reachlab import arm
from reachlab.compare import d_and_r
from reachlab.costs import MODELS
from reachlab.errors import ParameterError
from reachlab.features import min_jerk, path_features, signed_chord_distance
from reachlab.ocp import OcpSolution, get_solver

POSTURES = tuple(arm.POSTURES)
SINGLE_COSTS = tuple(m for m in MODELS if m != "hybrid")
FEATURES = (
    "rp", "mv_deg", "sipc", "joint_coupling_r2", "tpv", "vpeak_vmean", "cd",
    "shoulder_amplitude_deg", "elbow_amplitude_deg", "concave_lobe", "convex_lobe",
    "tpv_5pct", "vpeak_vmean_5pct",
)  # fmt: skip
ONSET = 0.05  # the paper's onset/offset: fingertip speed at 5 % of its peak (Motion analysis)
# The paper's "error on average" of MV is the root mean square over the postures: effort's
# d = 4520 is quoted as "more than 30° of error on average" (√(4520 / 5) = 30.1°).
BOOTSTRAP = 2000  # resamples of the participants for the intervals of d, r and the RMS error


def population_spec() -> dict[str, Any]:
    """The paper's reported population and protocol, each value with where it comes from."""
    text = resources.files("reachlab.data").joinpath("paper_population.json").read_text("utf-8")
    return json.loads(text)


@dataclass(frozen=True)
class Participant:
    """One simulated participant: an arm, and per posture the start angles (rad) and T (s)."""

    index: int
    subject: arm.Subject
    theta0: dict[str, np.ndarray]
    duration: dict[str, float]

    def to_dict(self) -> dict[str, Any]:
        return {
            "index": self.index,
            "mass": self.subject.mass,
            "height": self.subject.height,
            "theta0_deg": {p: np.degrees(v).round(3).tolist() for p, v in self.theta0.items()},
            "duration": {p: round(v, 4) for p, v in self.duration.items()},
        }


def draw_population(
    n: int | None = None, seed: int = 0, *, posture_sd_deg: float | None = None
) -> list[Participant]:
    """``n`` participants (default the paper's 20) drawn with ``seed`` from the data file's
    means and sds (truncated normals); ``posture_sd_deg`` overrides the assumed posture spread."""
    spec = population_spec()
    n = int(spec["subjects"]["n"]["value"]) if n is None else int(n)
    if not 1 <= n <= 1000:
        raise ParameterError(f"the population needs 1-1000 participants, not {n}")
    if int(seed) < 0:
        raise ParameterError(f"the seed must be a whole number >= 0, not {seed}")
    rng = np.random.default_rng(seed)
    cut = float(spec["subjects"]["truncation_sd"]["value"])

    def normal(mean: float, sd: float, size: int | tuple = n) -> np.ndarray:
        return mean + sd * np.clip(rng.standard_normal(size), -cut, cut)

    mass = normal(spec["subjects"]["mass_kg"]["mean"], spec["subjects"]["mass_kg"]["sd"])
    height = normal(spec["subjects"]["height_m"]["mean"], spec["subjects"]["height_m"]["sd"])
    sd = spec["postures"]["sd_deg"]["value"] if posture_sd_deg is None else posture_sd_deg
    nominal = spec["postures"]["nominal_deg"]
    dur = spec["durations_s"]
    offsets = normal(0.0, float(sd), (n, len(POSTURES), 2))
    durations = np.column_stack([normal(dur["mean"][p], dur["sd"][p]) for p in POSTURES])
    people = []
    for i in range(n):
        subject = arm.Subject.from_anthropometry(float(mass[i]), float(height[i]))
        theta0 = {
            p: np.radians(np.asarray(nominal[p], dtype=float) + offsets[i, k])
            for k, p in enumerate(POSTURES)
        }
        # the OCP needs θ2 in [0, π]; the nominal postures are well inside it
        theta0 = {p: np.clip(v, [-math.pi, 0.0], [math.pi, math.pi]) for p, v in theta0.items()}
        duration = {p: float(durations[i, k]) for k, p in enumerate(POSTURES)}
        people.append(Participant(i, subject, theta0, duration))
    return people


def geodesic_minimum_jerk(solution: OcpSolution, subject: arm.Subject, n: int = 200) -> dict:
    """The geodesic model as Text S1 §2.2.2 states it: the OCP's geodesic path, travelled with
    a minimum-jerk time course of the fingertip's arc length (10s³ − 15s⁴ + 6s⁵).

    The geodesic cost ∫ (θ̇ᵀMθ̇)^½ dt does not depend on how the path is timed, so the OCP's
    time course is whatever its constraints and regulariser leave; the path is the geodesic.
    Returns t, hand, theta, speed (n samples) and the path features of the retimed movement.
    """
    hand, theta = np.asarray(solution.hand), np.asarray(solution.theta)
    seg = np.linalg.norm(np.diff(hand, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    keep = np.concatenate([[True], seg > 0])
    T = float(solution.t[-1] - solution.t[0])
    tau = np.linspace(0.0, 1.0, n)
    s_new = s[-1] * min_jerk(tau)
    hand_new = np.column_stack([np.interp(s_new, s[keep], c[keep]) for c in hand.T])
    theta_new = np.column_stack([np.interp(s_new, s[keep], c[keep]) for c in theta.T])
    speed = s[-1] * (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / T  # d/dt of s(t), exact
    t = tau * T
    feats = path_features(t, hand_new, subject.L, theta=theta_new, speed=speed, bar_x=subject.bar_x)
    return {"t": t, "hand": hand_new, "theta": theta_new, "speed": speed, "features": feats}


def lobes(hand: np.ndarray) -> tuple[float, float]:
    """The largest deviation above (concave) and below (convex) the chord, over its length:
    sIPC is the larger of the two with its sign, so an S-shaped path's sIPC flips sign when
    one lobe outgrows the other."""
    hand = np.asarray(hand, dtype=float)
    d = signed_chord_distance(hand) / max(float(np.linalg.norm(hand[-1] - hand[0])), 1e-12)
    return float(max(d.max(), 0.0)), float(max(-d.min(), 0.0))


def _row(
    features: dict[str, Any], t: np.ndarray, hand: np.ndarray, speed: np.ndarray, L: float
) -> dict[str, float | None]:
    """A movement's features; ``*_5pct`` between onset and offset at 5 % of peak speed, as the
    paper treated its simulations ('treated using the methods described in ... Motion
    Analysis') and its recordings (Table 2)."""
    row = {k: features.get(k) for k in FEATURES}
    row["concave_lobe"], row["convex_lobe"] = lobes(hand)
    moving = np.flatnonzero(speed >= ONSET * speed.max())
    window = slice(int(moving[0]), int(moving[-1]) + 1)
    trimmed = path_features(t[window], hand[window], L, speed=speed[window])
    row["tpv_5pct"], row["vpeak_vmean_5pct"] = trimmed.tpv, trimmed.vpeak_vmean
    return row


def _fingertip_speed(sol: OcpSolution, subject: arm.Subject) -> np.ndarray:
    jac = arm.fingertip_jacobian(subject, sol.theta[:, 0], sol.theta[:, 1])
    return np.linalg.norm(np.einsum("tij,tj->ti", jac, sol.dtheta), axis=1)


def simulate_population(
    people: Sequence[Participant],
    *,
    models: Sequence[str] | None = None,
    postures: Sequence[str] = POSTURES,
    nodes: int | None = None,
    energy: str = "smooth",
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Every model from every posture of every participant: per model, posture and
    participant the features of the optimal movement (None where the solve did not converge).

    Each solve starts cold (the solver's deterministic strategy), as the nominal ``simulate``
    does: a warm start from a neighbour's optimum could pick another local optimum of the
    non-convex absolute work. The geodesic is also given Text S1's minimum-jerk time course
    (``geodesic_mj``, same path).
    """
    models = list(MODELS) if models is None else list(models)
    unknown = [m for m in models if m not in MODELS]
    if unknown:
        raise ParameterError(f"unknown model(s) {unknown}; expected some of {list(MODELS)}")
    bad = [p for p in postures if p not in arm.POSTURES]
    if bad:
        raise ParameterError(f"unknown posture(s) {bad}; expected some of {list(POSTURES)}")
    solver = get_solver("bar", nodes, energy)
    out: dict[str, dict[str, list]] = {m: {p: [] for p in postures} for m in models}
    if "geodesic" in models:
        out["geodesic_mj"] = {p: [] for p in postures}
    failures: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    for model in models:
        for posture in postures:
            for person in people:
                sol = solver.solve(
                    MODELS[model],
                    person.subject,
                    person.theta0[posture],
                    person.duration[posture],
                )
                ok = bool(sol.converged)
                out[model][posture].append(
                    _row(
                        sol.features.to_dict(),
                        sol.t,
                        sol.hand,
                        _fingertip_speed(sol, person.subject),
                        person.subject.L,
                    )
                    if ok
                    else None
                )
                if not ok:
                    failures.append(
                        {
                            "model": model,
                            "posture": posture,
                            "participant": person.index,
                            "status": sol.status,
                        }
                    )
                if model == "geodesic":
                    mj = geodesic_minimum_jerk(sol, person.subject)
                    out["geodesic_mj"][posture].append(
                        _row(
                            mj["features"].to_dict(),
                            mj["t"],
                            mj["hand"],
                            mj["speed"],
                            person.subject.L,
                        )
                        if ok
                        else None
                    )
            if progress is not None:
                progress(f"{model} from {posture}: {time.perf_counter() - t0:.0f} s")
    return {"features": out, "not_converged": failures, "seconds": time.perf_counter() - t0}


def summarise(features: dict[str, dict[str, list]]) -> dict[str, dict[str, dict]]:
    """Per model, posture and feature: mean, sd (ddof 1) and n over the converged participants."""
    table: dict[str, dict[str, dict]] = {}
    for model, by_posture in features.items():
        table[model] = {}
        for posture, rows in by_posture.items():
            entry = {}
            for name in FEATURES:
                vals = np.array([r[name] for r in rows if r is not None and r[name] is not None])
                entry[name] = {
                    "mean": float(vals.mean()) if len(vals) else None,
                    "sd": float(vals.std(ddof=1)) if len(vals) > 1 else None,
                    "n": len(vals),
                }
            table[model][posture] = entry
    return table


def _means(summary: dict, model: str, name: str, postures=POSTURES) -> list[float | None]:
    return [summary[model][p][name]["mean"] for p in postures]


def _matrix(rows_by_posture: dict[str, list], name: str) -> np.ndarray:
    """(participants, postures) values of one feature, NaN where the solve did not converge."""
    return np.array(
        [[np.nan if r is None else r[name] for r in rows_by_posture[p]] for p in POSTURES]
    ).T


def mv_statistics(
    values: np.ndarray, measured: Sequence[float], *, seed: int = 0, resamples: int = BOOTSTRAP
) -> dict[str, Any]:
    """Fig. 9B's d and r of the population means per posture against the measured means, the
    RMS error √(d/5), and their 95 % intervals over participants resampled with replacement."""
    measured = np.asarray(measured, dtype=float)

    def stats(v: np.ndarray) -> tuple[float, float, float]:
        got = d_and_r(np.nanmean(v, axis=0).tolist(), measured.tolist())
        d = float("nan") if got["d"] is None else got["d"]
        r = float("nan") if got["r"] is None else got["r"]
        return d, r, math.sqrt(d / max(got["n"], 1))

    d, r, rms = stats(values)
    rng = np.random.default_rng(seed)
    n = len(values)
    boot = np.array([stats(values[rng.integers(0, n, n)]) for _ in range(resamples)])
    lo, hi = np.nanpercentile(boot, [2.5, 97.5], axis=0)
    return {
        "d": d,
        "r": r,
        "rms_error_deg": rms,
        "d_95": [float(lo[0]), float(hi[0])],
        "r_95": [float(lo[1]), float(hi[1])],
        "rms_error_95": [float(lo[2]), float(hi[2])],
        "mean_abs_error_deg": float(np.mean(np.abs(np.nanmean(values, axis=0) - measured))),
        "n": len(measured),
    }


def sipc_distance(
    a: dict[str, list], b: dict[str, list], *, seed: int = 0, resamples: int = BOOTSTRAP
) -> tuple[float, list[float], str]:
    """‖mean sIPC of a − of b‖ over the postures, its 95 % interval (participants resampled,
    the same ones for both models) and each posture's share of the squared distance."""
    va, vb = _matrix(a, "sipc"), _matrix(b, "sipc")

    def dist(idx: np.ndarray) -> float:
        return float(np.linalg.norm(np.nanmean(va[idx], axis=0) - np.nanmean(vb[idx], axis=0)))

    n = len(va)
    rng = np.random.default_rng(seed)
    boot = [dist(rng.integers(0, n, n)) for _ in range(resamples)]
    diff2 = (np.nanmean(va, axis=0) - np.nanmean(vb, axis=0)) ** 2
    share = ", ".join(
        f"{p} {100 * x / diff2.sum():.0f} %" for p, x in zip(POSTURES, diff2, strict=True)
    )
    return dist(np.arange(n)), [float(x) for x in np.percentile(boot, [2.5, 97.5])], share


def figure9(
    summary: dict, features: dict[str, dict[str, list]], spec: dict | None = None
) -> dict[str, Any]:
    """Fig. 9's statistics per model: d and r for MV against the paper's experimental means
    (the only task parameter whose means the text quotes), with 95 % intervals over
    participants; sIPC sign agreement with the paper's reported signs; RP, sIPC and r² have no
    experimental value per posture in the text (said so), their population means given."""
    spec = population_spec() if spec is None else spec
    exp = spec["experimental_means"]
    mv_meas = [float(exp["mv_deg"]["values"][p]) for p in POSTURES]
    signs = [int(exp["sipc_sign"]["values"][p]) for p in POSTURES]
    out: dict[str, Any] = {
        "experimental": {
            "mv_deg": dict(zip(POSTURES, mv_meas, strict=True)),
            "sipc_sign": dict(zip(POSTURES, signs, strict=True)),
        },
        "no_experimental_value": {
            "rp": exp["rp"]["where"],
            "sipc": exp["sipc_sign"]["where"],
            "joint_coupling_r2": exp["joint_coupling_r2"]["where"],
        },
        "models": {},
    }
    for model in summary:
        sipc = _means(summary, model, "sipc")
        out["models"][model] = {
            "mv": {
                **mv_statistics(_matrix(features[model], "mv_deg"), mv_meas),
                "per_posture": dict(zip(POSTURES, _means(summary, model, "mv_deg"), strict=True)),
            },
            "sipc": {
                "per_posture": dict(zip(POSTURES, sipc, strict=True)),
                "signs_agree": [
                    None if v is None else bool(np.sign(v) == e)
                    for v, e in zip(sipc, signs, strict=True)
                ],
            },
            "rp": {"per_posture": dict(zip(POSTURES, _means(summary, model, "rp"), strict=True))},
            "joint_coupling_r2": {
                "per_posture": dict(
                    zip(POSTURES, _means(summary, model, "joint_coupling_r2"), strict=True)
                )
            },
        }
    return out


def ranking(fig9: dict) -> dict[str, Any]:
    """Models ordered by MV d (smallest first), the one ranking the paper's text allows.

    Table 3 itself (IOC fitting errors per participant) needs the recordings; Fig. 8's Δpaths
    likewise: neither can be recomputed from the paper's text."""
    ds = {m: v["mv"]["d"] for m, v in fig9["models"].items() if v["mv"]["d"] is not None}
    order = sorted(ds, key=ds.get)
    return {
        "by_mv_d": order,
        "mv_d": {m: ds[m] for m in order},
        "table3": "not recomputable: Table 3 is the IOC error on the recorded trials, which the "
        "paper does not publish",
        "fig8_delta_paths": "not recomputable: needs the recorded mean paths",
    }


def figure10(summary: dict, spec: dict | None = None) -> dict[str, Any]:
    """Fig. 10 (hybrid) and Fig. 9D: joint coupling and amplitudes, the speed profile's shape."""
    spec = population_spec() if spec is None else spec
    exp = spec["experimental_means"]
    hybrid = summary.get("hybrid")
    if hybrid is None:
        return {}
    return {
        "experimental": {
            "joint_coupling_r2": {
                "mean": exp["joint_coupling_r2"]["mean"],
                "sd": exp["joint_coupling_r2"]["sd"],
            },
            "tpv": exp["tpv"]["values"],
            "vpeak_vmean": exp["vpeak_vmean"]["values"],
        },
        "hybrid": {
            name: {p: hybrid[p][name] for p in POSTURES}
            for name in (
                "joint_coupling_r2",
                "shoulder_amplitude_deg",
                "elbow_amplitude_deg",
                "tpv",
                "vpeak_vmean",
                "cd",
            )
        },
    }


def _fmt(values: Sequence[float | None], digits: int = 3) -> str:
    return ", ".join("—" if v is None else f"{v:.{digits}f}" for v in values)


def _population_correlations(
    features: dict, people: Sequence[Participant], model: str, posture: str, name: str
) -> dict[str, float]:
    """Correlation across participants of one feature with each drawn parameter: which of the
    participant's values the feature follows (a measured cause, not a guess)."""
    rows = features[model][posture]
    idx = [i for i, r in enumerate(rows) if r is not None]
    if len(idx) < 3:
        return {}
    y = np.array([rows[i][name] for i in idx])
    nominal = arm.POSTURES[posture].theta
    xs = {
        "mass": [people[i].subject.mass for i in idx],
        "height": [people[i].subject.height for i in idx],
        "duration": [people[i].duration[posture] for i in idx],
        "shoulder_offset": [people[i].theta0[posture][0] - nominal[0] for i in idx],
        "elbow_offset": [people[i].theta0[posture][1] - nominal[1] for i in idx],
    }
    out = {}
    for k, x in xs.items():
        x = np.asarray(x, dtype=float)
        if x.std() > 0 and y.std() > 0:
            out[k] = round(float(np.corrcoef(x, y)[0, 1]), 3)
    return out


def claims(result: dict[str, Any], people: Sequence[Participant]) -> list[dict[str, Any]]:
    """The claims table: each claim of the paper this population can check, the paper's value,
    reachlab's (population mean ± sd, or [95 % interval] over participants), whether they agree
    and, for each disagreement, its measured cause (figures from this run; the sensitivity
    table is ``bench/paper_sensitivity.py``, ``docs/paper_population.md``).

    Agreement: a quoted number agrees when it lies inside reachlab's
    95 % interval widened by the paper's rounding (half its last digit: "4°" ± 0.5°,
    "r = 0.99" ± 0.005, "1.875" ± 0.0005, "TPV 0.5" ± 0.05); a sign or ordering claim when the
    population means have it at every posture the claim names; an experimental mean ± sd
    when reachlab's mean is within the sd; "quasi-straight" is |sIPC| < 0.05 and "frozen" a
    joint moving under 10° (the paper's own threshold for P1's shoulder)."""
    s, f9, feats = result["summary"], result["figure9"], result["features"]
    rows: list[dict[str, Any]] = []

    def add(claim, where, paper, reachlab, agrees, cause=None):
        rows.append(
            {
                "claim": claim,
                "where": where,
                "paper": paper,
                "reachlab": reachlab,
                "agrees": bool(agrees),
                "cause": None if agrees else cause,
            }
        )

    def ms(model, posture, name, digits=3):
        e = s[model][posture][name]
        if e["mean"] is None:
            return "—"
        sd = "" if e["sd"] is None else f" ± {e['sd']:.{digits}f}"
        return f"{e['mean']:.{digits}f}{sd}"

    def mv(model):
        return f9["models"][model]["mv"]

    exp_mv = f9["experimental"]["mv_deg"]

    # ---- MV (Fig. 9B) --------------------------------------------------------------------
    # agreement: the paper's figure inside reachlab's 95 % interval over participants, widened
    # by the paper's rounding (half its last digit)
    def inside(value: float, interval: Sequence[float], rounding: float) -> bool:
        return interval[0] - rounding <= value <= interval[1] + rounding

    spread = population_spec()["postures"]["sd_deg"]["value"]
    geometry_cause = "not measured: the geometry-only angle-jerk model was not run"
    if "angle_jerk" in s:
        aj_err = {p: s["angle_jerk"][p]["mv_deg"]["mean"] - exp_mv[p] for p in POSTURES}
        worst = max(aj_err, key=lambda p: abs(aj_err[p]))
        geometry_cause = (
            f"the angle-jerk model depends only on the start posture and L, yet its MV is "
            f"{aj_err[worst]:+.1f}° off at {worst} (errors "
            f"{_fmt([aj_err[p] for p in POSTURES], 1)}° at P1-P5): the start postures (the "
            f"text's nominal ones ± the assumed {spread}°) are not the measured ones the paper "
            "simulated, which it does not report"
        )
    for model, paper_r, paper_rms in (
        ("hybrid", 0.99, 4.0),
        ("angle_jerk", 0.99, 4.0),
        ("angle_acceleration", 0.99, 4.0),
        ("energy", 0.95, 13.0),
    ):
        if model not in s:
            continue
        st = mv(model)
        ok = inside(paper_r, st["r_95"], 0.005) and inside(paper_rms, st["rms_error_95"], 0.5)
        cause = geometry_cause
        if model == "energy" and not ok:
            errors = [s[model][p]["mv_deg"]["mean"] - exp_mv[p] for p in POSTURES]
            cause = (
                f"reachlab's energy model errs less than the paper's ({st['rms_error_deg']:.1f}° "
                f"against 13°) and its error comes from other postures than the smoothness "
                f"models' (errors {_fmt(errors, 1)}°); {geometry_cause}"
            )
        add(
            f"{model}: MV correlation r and error (RMS over P1-P5)",
            "Results, Direct optimal control verification and comparison; Fig. 9B",
            f"r = {paper_r}, error ≈ {paper_rms:.0f}°",
            f"r = {st['r']:.3f} [{st['r_95'][0]:.3f}, {st['r_95'][1]:.3f}], error "
            f"{st['rms_error_deg']:.1f}° [{st['rms_error_95'][0]:.1f}, "
            f"{st['rms_error_95'][1]:.1f}] (d = {st['d']:.0f}); MV "
            f"{_fmt(list(st['per_posture'].values()), 1)}° vs {_fmt(list(exp_mv.values()), 0)}°",
            ok,
            cause,
        )
    if "effort" in s:
        st = mv("effort")
        ok = inside(4520, st["d_95"], 0.5) and inside(0.33, st["r_95"], 0.005)
        add(
            "effort: the most discrepant MV (error > 30°, d = 4520, r = 0.33)",
            "Results, Direct optimal control verification and comparison; Fig. 9B",
            "d = 4520, r = 0.33",
            f"d = {st['d']:.0f} [{st['d_95'][0]:.0f}, {st['d_95'][1]:.0f}], r = {st['r']:.2f} "
            f"[{st['r_95'][0]:.2f}, {st['r_95'][1]:.2f}], error {st['rms_error_deg']:.1f}°",
            ok,
            f"effort's MV {_fmt(list(st['per_posture'].values()), 1)}°; {geometry_cause}",
        )
    seq = {m: [np.sign(v) for v in mv(m)["per_posture"].values()] for m in s if m in f9["models"]}
    exp_seq = [np.sign(exp_mv[p]) for p in POSTURES]
    for model in ("hybrid", "angle_jerk", "angle_acceleration"):
        if model in seq:
            add(
                f"{model}: movement directions down-up-up-up-down (P1-P5)",
                "Results, Direct optimal control: MV",
                "down, up, up, up, down",
                _fmt(list(mv(model)["per_posture"].values()), 1) + "°",
                seq[model] == exp_seq,
                "see MV per posture",
            )
    # ---- sIPC (Fig. 9C) ------------------------------------------------------------------
    for model, sign, claim in (
        ("angle_jerk", -1, "angle jerk predicts convex paths from P2 and P3"),
        ("angle_acceleration", -1, "angle acceleration predicts convex paths from P2 and P3"),
        ("energy", 1, "energy predicts concave paths from P2 and P3"),
        ("hybrid", 1, "hybrid predicts concave paths from P2 and P3 (d = 0.001, r = 0.97)"),
        ("torque", 1, "torque predicts concave paths from P2 and P3"),
    ):
        if model not in s:
            continue
        vals = [s[model][p]["sipc"]["mean"] for p in ("P2", "P3")]
        ok = all(v is not None and np.sign(v) == sign for v in vals)
        cause = None
        if not ok:
            bad = [p for p, v in zip(("P2", "P3"), vals, strict=True) if np.sign(v) != sign]
            corr = {p: _population_correlations(feats, people, model, p, "sipc") for p in bad}
            n_sign = {
                p: sum(1 for r in feats[model][p] if r is not None and np.sign(r["sipc"]) == sign)
                for p in bad
            }
            cause = "; ".join(
                f"{p}: {n_sign[p]}/{len(feats[model][p])} participants have the paper's sign; "
                f"the path is S-shaped, a convex lobe of {ms(model, p, 'convex_lobe')} then a "
                f"concave one of {ms(model, p, 'concave_lobe')} (largest deviation over the "
                "chord), and sIPC takes the sign of the larger: it flips when one outgrows the "
                f"other; across participants sIPC follows {corr[p]} (correlations)"
                for p in bad
            ) + (
                "; the solves are not a local optimum of the start: multistart=4 changes no "
                "participant's optimum (bench/paper_sensitivity.py, docs/paper_population.md)"
            )
        add(
            claim,
            "Results, Direct optimal control: sIPC, Fig. 9C",
            "concave (> 0)" if sign > 0 else "convex (< 0)",
            f"P2 {ms(model, 'P2', 'sipc')}, P3 {ms(model, 'P3', 'sipc')}",
            ok,
            cause,
        )
    if "energy" in s and "hybrid" in s:
        vals = [
            (s["energy"][p]["sipc"]["mean"], s["hybrid"][p]["sipc"]["mean"]) for p in ("P2", "P3")
        ]
        add(
            "energy overestimates the concavity at P2/P3 (more concave than the hybrid)",
            "Results, Direct optimal control: sIPC",
            "energy sIPC > hybrid sIPC at P2, P3",
            f"energy {_fmt([v[0] for v in vals])}, hybrid {_fmt([v[1] for v in vals])}",
            all(e > h for e, h in vals),
            "see the values",
        )
    if "hybrid" in s:
        sipc = [s["hybrid"][p]["sipc"]["mean"] for p in POSTURES]
        exp_sign = list(f9["experimental"]["sipc_sign"].values())
        agree = [np.sign(v) == e for v, e in zip(sipc, exp_sign, strict=True)]
        add(
            "hybrid: the curvature sequence concave-concave-concave-convex-concave (P1-P5)",
            "Results, Shape of the finger paths and Direct optimal control, Fig. 9C",
            "+, +, +, −, +",
            _fmt(sipc),
            all(agree),
            f"postures with the other sign: "
            f"{[p for p, a in zip(POSTURES, agree, strict=True) if not a]}; the paper quotes no "
            "experimental sIPC value, so d and r cannot be recomputed",
        )
    for model in ("geodesic", "hand_jerk"):
        if model in s:
            vals = [abs(s[model][p]["sipc"]["mean"]) for p in ("P2", "P3")]
            claim = (
                "geodesic: quasi-straight paths from P2/P3"
                if model == "geodesic"
                else "hand jerk: the shortest (straight) Euclidean path"
            )
            add(
                claim,
                "Results / Discussion",
                "|sIPC| small (quasi-straight)",
                f"|sIPC| P2 {vals[0]:.3f}, P3 {vals[1]:.3f}",
                max(vals) < 0.05,
                "the predicted path is visibly curved",
            )
    # The paper's sIPC d's bound how far two models' sIPC can be apart whatever the unquoted
    # experimental values: ‖a − b‖ lies between |√d_a − √d_b| and √d_a + √d_b (triangle
    # inequality over the five postures), each d widened by its rounding.
    paper_d = {"hybrid": 0.001, "angle_jerk": 0.016, "geodesic": 0.005}
    for a, b in (("hybrid", "angle_jerk"), ("hybrid", "geodesic"), ("angle_jerk", "geodesic")):
        if a not in feats or b not in feats:
            continue
        lo_a, hi_a = (math.sqrt(paper_d[a] + e) for e in (-0.0005, 0.0005))
        lo_b, hi_b = (math.sqrt(paper_d[b] + e) for e in (-0.0005, 0.0005))
        bound = (max(0.0, lo_a - hi_b, lo_b - hi_a), hi_a + hi_b)
        dist, interval, share = sipc_distance(feats[a], feats[b])
        ok = interval[0] <= bound[1] and interval[1] >= bound[0]
        gaps = {p: abs(s[a][p]["sipc"]["mean"] - s[b][p]["sipc"]["mean"]) for p in POSTURES}
        worst_gap = max(gaps.items(), key=lambda kv: kv[1])
        add(
            f"sIPC: {a} and {b} are as far apart as the paper's d's allow "
            f"(d = {paper_d[a]} and {paper_d[b]})",
            "Results, Direct optimal control: sIPC, Fig. 9C (d values; triangle inequality)",
            f"‖{a} − {b}‖ over P1-P5 in [{bound[0]:.3f}, {bound[1]:.3f}]",
            f"{dist:.3f} [{interval[0]:.3f}, {interval[1]:.3f}]",
            ok,
            f"the distance comes from {share} (share of the squared distance per posture); "
            f"the largest single-posture difference, {worst_gap[1]:.3f} at {worst_gap[0]}, "
            f"{'alone exceeds' if worst_gap[1] > bound[1] else 'is within'} the bound: "
            f"{a} {_fmt([s[a][p]['sipc']['mean'] for p in POSTURES])}, "
            f"{b} {_fmt([s[b][p]['sipc']['mean'] for p in POSTURES])} at P1-P5; the paper's "
            "per-posture sIPC are only plotted, so which of the two sits elsewhere in the "
            "paper cannot be told",
        )
    # ---- joint coupling (Fig. 9D) and Fig. 10 --------------------------------------------
    for model in ("angle_jerk",):
        if model in s:
            vals = [s[model][p]["joint_coupling_r2"]["mean"] for p in POSTURES]
            add(
                "angle jerk: joint coupling maximal (r² = 1) in all cases",
                "Results, Direct optimal control: joint coupling, Fig. 9D",
                "r² = 1",
                _fmt(vals),
                min(vals) > 0.99,
                "joint-space path not straight",
            )
    if "hybrid" in s:
        r2 = {p: s["hybrid"][p]["joint_coupling_r2"]["mean"] for p in POSTURES}
        low, high = [r2["P1"], r2["P4"]], [r2["P2"], r2["P3"], r2["P5"]]
        add(
            "hybrid: reproduces the low joint coupling of P1 and P4",
            "Results, Direct optimal control: joint coupling, Fig. 9D; Fig. 4D",
            "r² lower at P1, P4 than at P2, P3, P5",
            _fmt(list(r2.values())),
            max(low) < min(high),
            f"r² at P1/P4 {_fmt(low)} is not below P2/P3/P5 {_fmt(high)}: from P4 the hybrid "
            f"barely moves the elbow ({ms('hybrid', 'P4', 'elbow_amplitude_deg', 1)}°), and "
            "monotonically, where the participants' elbow went back and forth (Results, "
            "Time-course: non-monotonic at P4); the paper's own Fig. 10A notes the hybrid "
            "misses 'posture P4 at the elbow joint'",
        )
        overall = float(np.nanmean([v for v in r2.values() if v is not None]))
        add(
            "hybrid: joint coupling like the experiment's (r² = 0.88 ± 0.09 over postures)",
            "Results, Time-course of joint and finger trajectories",
            "0.88 ± 0.09",
            f"{overall:.3f}",
            abs(overall - 0.88) <= 0.09,
            "the hybrid's mean r² is more than one sd from the experiment's",
        )
    if "energy" in s and "hybrid" in s:
        pairs = [
            (
                s["energy"][p]["joint_coupling_r2"]["mean"],
                s["hybrid"][p]["joint_coupling_r2"]["mean"],
            )
            for p in ("P1", "P4")
        ]
        add(
            "energy over-evaluates the decrease of joint coupling at P1 and P4",
            "Results, Direct optimal control: joint coupling",
            "energy r² < hybrid r² at P1, P4",
            f"energy {_fmt([a for a, _ in pairs])}, hybrid {_fmt([b for _, b in pairs])}",
            all(a < b for a, b in pairs),
            "see the values",
        )
        sh = s["energy"]["P1"]["shoulder_amplitude_deg"]["mean"]
        el = s["energy"]["P4"]["elbow_amplitude_deg"]["mean"]
        add(
            "energy: elbow-only rotation from P1, shoulder-only from P4",
            "Results, Direct optimal control: joint coupling",
            "the other joint nearly frozen",
            f"shoulder at P1 {sh:.1f}°, elbow at P4 {el:.1f}°",
            sh < 10 and el < 10,
            "the other joint moves more than 10°",
        )
    if "hybrid" in s:  # Fig. 10B; speed profiles measured as the paper did (5 % thresholds)
        exp = population_spec()["experimental_means"]
        tpv = [s["hybrid"][p]["tpv_5pct"]["mean"] for p in POSTURES]
        exp_tpv = list(exp["tpv"]["values"].values())
        add(
            "hybrid: the deceleration is always shorter than in reality (TPV above the data's)",
            "Results, Direct optimal control: Fig. 10B; Table 2",
            f"TPV {_fmt(exp_tpv, 2)}",
            _fmt(tpv),
            all(a > b for a, b in zip(tpv, exp_tpv, strict=True)),
            "the hybrid's TPV is not above the data's at every posture",
        )
        ratio = [s["hybrid"][p]["vpeak_vmean_5pct"]["mean"] for p in POSTURES]
        exp_ratio = exp["vpeak_vmean"]["values"]
        exp_sd = exp["vpeak_vmean"]["sd"]
        smooth = {
            m: _fmt([s[m][p]["vpeak_vmean_5pct"]["mean"] for p in POSTURES], 2)
            for m in ("angle_acceleration", "energy")
            if m in s
        }
        add(
            "hybrid: finger speed profiles like the data's (Fig. 10B: 'globally superimposed', "
            "deceleration a little longer in reality)",
            "Results, Direct optimal control: Fig. 10B; Table 2 (Vpeak/Vmean)",
            f"data Vpeak/Vmean {_fmt(list(exp_ratio.values()), 2)} "
            f"(± {_fmt(list(exp_sd.values()), 2)})",
            _fmt(ratio, 2),
            all(abs(ratio[k] - exp_ratio[p]) <= exp_sd[p] for k, p in enumerate(POSTURES)),
            "the hybrid's profile is flatter than the participants' (both measured between the "
            "5 % thresholds): its angle-acceleration term makes flat profiles (angle "
            f"acceleration alone: {smooth.get('angle_acceleration', '—')}; energy alone: "
            f"{smooth.get('energy', '—')}); not a matter of the thresholds, which lower every "
            "model's ratio alike (minimum jerk 1.875 → 1.65)",
        )
    # ---- geodesic time course and hand jerk speed profile ----------------------------------
    for model, label in (("geodesic", "OCP time course"), ("geodesic_mj", "Text S1 §2.2.2")):
        if model in s:
            tpv = [s[model][p]["tpv"]["mean"] for p in POSTURES]
            vr = [s[model][p]["vpeak_vmean"]["mean"] for p in POSTURES]
            ok = all(abs(t - 0.5) <= 0.05 for t in tpv) and all(abs(v - 1.875) <= 5e-4 for v in vr)
            add(
                f"geodesic ({label}): minimum-jerk velocity profile along the path",
                "Text S1 §2.2.2",
                "TPV 0.5, Vpeak/Vmean 1.875",
                f"TPV {_fmt(tpv, 2)}; Vpeak/Vmean {_fmt(vr, 2)}",
                ok,
                "the OCP's geodesic cost does not fix the time course (it is invariant to "
                "re-timing): its timing is left to the bounds and the control regulariser; "
                "'geodesic_mj' gives the paper's time course on the same path",
            )
    if "hand_jerk" in s:
        tpv = [s["hand_jerk"][p]["tpv"]["mean"] for p in POSTURES]
        vr = [s["hand_jerk"][p]["vpeak_vmean"]["mean"] for p in POSTURES]
        ok = all(abs(t - 0.5) <= 0.05 for t in tpv) and all(abs(v - 1.875) <= 5e-4 for v in vr)
        add(
            "hand jerk: Vpeak/Vmean = 1.875, TPV = 0.5",
            "Results, Time-course",
            "TPV 0.5, Vpeak/Vmean 1.875",
            f"TPV {_fmt(tpv, 2)}; Vpeak/Vmean {_fmt(vr, 2)}",
            ok,
            "(Σ)'s equilibrium start and end (θ̈ = 0 and τ̇ = 0, Text S1 Eq. 6) hold the hand "
            "jerk at zero at both ends, where the 5th-order polynomial has 60 D/T³, and the "
            "bound |μ| ≤ 5000 N·m/s² (Text S1 Eq. 3), active at both ends, limits how fast it "
            "builds: the movement starts and stops more gently (within 0.5 mm of the "
            "polynomial at P2) and peaks higher; the same at 20, 40 and 80 intervals",
        )
    # ---- the central comparison -------------------------------------------------------------
    singles = [m for m in SINGLE_COSTS if m in f9["models"]]
    if {"hybrid", "angle_acceleration", "energy"} <= set(s) and singles:
        d_h = mv("hybrid")["d"]
        better = [m for m in singles if mv(m)["d"] is not None and mv(m)["d"] < d_h]
        add(
            "the hybrid predicts MV at least as well as every single cost "
            "(the paper: as well as angle jerk/acceleration, better than the rest)",
            "Results, Direct optimal control, Fig. 9B",
            "hybrid and angle jerk/acc. ≈ 4°",
            f"hybrid d = {d_h:.0f}; single costs with a smaller d: "
            + (", ".join(f"{m} {mv(m)['d']:.0f}" for m in better) or "none"),
            not [m for m in better if m not in ("angle_jerk", "angle_acceleration")],
            "the hybrid's MV follows its smoothness term's (P2: hybrid "
            f"{s['hybrid']['P2']['mv_deg']['mean']:.1f}°, angle acceleration "
            f"{s['angle_acceleration']['P2']['mv_deg']['mean']:.1f}°, energy "
            f"{s['energy']['P2']['mv_deg']['mean']:.1f}°, data 25°), and so carries the start "
            f"postures' geometry error: {geometry_cause}",
        )
    return rows


# Claims the population cannot check, and why (each needs what the paper shows only as a plot
# or does not publish).
NOT_CHECKABLE = [
    {"claim": "RP errors: angle jerk/acceleration ≈ 5 cm (6 % of L), hybrid ≈ 8 cm, "
     "energy ≈ 11 cm, "
     "effort up to 23 cm (22× the best model's d)",
     "where": "Results, Direct optimal control: RP, Fig. 9A",
     "why": "the experimental RP per posture is only plotted (Fig. 4A)"},
    {"claim": "sIPC d and r: hybrid d = 0.001, r = 0.97; angle jerk/acceleration d = 0.016, "
     "r = 0.69; geodesic d = 0.005, r = 0.94",
     "where": "Results, Direct optimal control: sIPC, Fig. 9C",
     "why": "the experimental sIPC per posture is only plotted (Fig. 4C); the claims table "
     "checks what the d's imply between models instead"},
    {"claim": "Δpaths: hybrid best; energy and angle jerk/acceleration good; torque worst",
     "where": "Fig. 8", "why": "needs the recorded mean paths"},
    {"claim": "IOC fitting errors per participant (1.7-6.5 cm); energy ≈ 40 % and joint "
     "smoothness ≈ 35 % of the cost",
     "where": "Table 3, Figs. 5-6", "why": "needs the recordings (the IOC fits them)"},
]  # fmt: skip


def run_paper(
    n: int | None = None,
    seed: int = 0,
    *,
    models: Sequence[str] | None = None,
    nodes: int | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """The whole reproduction: population, every model, Figs. 9-10, ranking and claims table."""
    people = draw_population(n, seed)
    sim = simulate_population(people, models=models, nodes=nodes, progress=progress)
    summary = summarise(sim["features"])
    result: dict[str, Any] = {
        "seed": seed,
        "n_participants": len(people),
        "population": [p.to_dict() for p in people],
        "summary": summary,
        "features": sim["features"],
        "not_converged": sim["not_converged"],
        "seconds": sim["seconds"],
    }
    result["figure9"] = figure9(summary, sim["features"])
    result["ranking"] = ranking(result["figure9"])
    result["figure10"] = figure10(summary)
    result["claims"] = claims(result, people)
    result["not_checkable"] = NOT_CHECKABLE
    return result
