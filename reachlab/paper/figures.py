"""Figs. 9-10 as the paper computes them: per model and posture the mean over participants,
then d = Σ (p_sim − p_meas)² and r across the five postures against the paper's experimental
means (intervals by resampling the participants), the models' ranking, and Fig. 10's profiles."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from reachlab.compare import d_and_r
from reachlab.paper.population import POSTURES, population_spec
from reachlab.paper.simulate import FEATURES

# The paper's "error on average" of MV is the root mean square over the postures: effort's
# d = 4520 is quoted as "more than 30° of error on average" (√(4520 / 5) = 30.1°).
BOOTSTRAP = 2000  # resamples of the participants for the intervals of d, r and the RMS error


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
