"""A synthetic subject's generating mix is judged by its own threshold: Φ* + its own noise term,
recomputed here directly from the bootstrap's resamples with Φ1."""

from __future__ import annotations

import math

import numpy as np
import pytest

from reachlab.aggregate import aggregate
from reachlab.arm import Subject
from reachlab.compare import measured_condition
from reachlab.ioc.conditions import resample_conditions
from reachlab.ioc.metrics import Phi1
from reachlab.study import ioc_conditions, run_subject
from tests.tiny_subject import analysed_by_condition, tiny_study

pytestmark = pytest.mark.slow


def test_the_generating_mix_gets_its_own_threshold(tmp_path) -> None:
    tiny = tiny_study(tmp_path)
    rec = tiny["record"]
    subject = Subject.from_anthropometry(rec["mass"], rec["height"])
    trials = analysed_by_condition(tiny, subject)
    seed = 2
    out = run_subject(
        subject, trials, models=["hybrid"],
        ioc_options={"costs": ["angle_acceleration", "energy"], "nodes": 10,
                     "max_evaluations": 3},
        uncertainty={"bootstrap": 3, "profile": True, "seed": seed},
        generating={"weights": rec["weights"]},
    )  # fmt: skip
    ioc, gen = out["ioc"], out["generating"]
    ident, unc = ioc["identifiability"], ioc["uncertainty"]
    assert ident["noise_per_mix"] and gen["converged"]
    # S_b = [Φ_b(truth) − min Φ_b] − [Φ(truth) − Φ*] on every used resample, by Φ1 itself
    conds = ioc_conditions([measured_condition(n, ts) for n, ts in trials.items()])
    hands = [np.asarray(gen["hands"][c.name]) for c in conds]

    def phi(cs) -> float:
        return float(np.mean([Phi1(c.paths).errors(h).phi for c, h in zip(cs, hands, strict=True)]))

    assert phi(conds) == pytest.approx(gen["phi"], rel=1e-12)
    # Φ*: the lowest Φ the fit saw (the best mix's, should the parsimony rule report a pure cost)
    phi_star = min(ioc["phi"], (ioc.get("parsimony") or {}).get("best_mix", {}).get("phi", 1.0))
    assert ident["phi_optimum"] == pytest.approx(phi_star, rel=1e-12)
    s = []
    for r in unc["resamples"]:
        pb = phi(resample_conditions(conds, seed, r["index"]))
        s.append(pb - min(r["phi"], pb) - (gen["phi"] - phi_star))
    k = math.ceil((len(s) + 1) * unc["level"])  # 4 of 3: the largest
    noise = max(0.0, sorted(s)[min(k, len(s)) - 1])
    expected = phi_star + noise
    assert ident["generating_phi_threshold"] == pytest.approx(expected, rel=1e-9)
    # and the recovery check compares the truth's Φ with it
    per = aggregate({"tiny": out})["recovery"]["per_subject"]["tiny"]
    assert per["true_within_phi_floor"] is (gen["phi"] <= expected)
