"""The claims table: each claim of the paper the simulated population can check, the paper's
value, reachlab's, whether they agree and, for each disagreement, its measured cause; and the
claims it cannot check, with why."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from reachlab import arm
from reachlab.paper.figures import sipc_distance
from reachlab.paper.population import POSTURES, SINGLE_COSTS, Participant, population_spec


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
