"""The bootstrap as units of work (what a service's job parts run): one resample per call from a
stored fit, aggregated afterwards, gives exactly ``bootstrap``'s numbers for the same seed."""

from __future__ import annotations

import dataclasses
import json

import pytest

from reachlab.arm import Subject
from reachlab.costs import weights_vector
from reachlab.errors import ParameterError
from reachlab.ioc import run_ioc
from reachlab.ioc.result import IocResult
from reachlab.ioc.synthetic import synthetic_conditions
from reachlab.ioc.uncertainty.bootstrap import (
    aggregate_bootstrap,
    bootstrap,
    bootstrap_resample,
    bootstrap_setup,
)

NODES = 10


def test_resamples_one_by_one_from_a_stored_fit_equal_the_bootstrap() -> None:
    subject = Subject.from_anthropometry(70.0, 1.76)
    truth = weights_vector(weights={"angle_acceleration": 0.1, "energy": 1.0})
    conds, _ = synthetic_conditions(subject, truth, ("P1", "P2"), trials=3, seed=4, nodes=NODES)
    fit = run_ioc(subject, conds, method="fast", costs=["angle_acceleration", "energy"],
                  nodes=NODES)  # fmt: skip
    whole = bootstrap(subject, conds, fit, 4, seed=3, nodes=NODES)
    # as a job part sees it: the fit back from its JSON, resamples in any order, results as JSON
    stored = IocResult.from_dict(json.loads(json.dumps(fit.to_dict())))
    setup = bootstrap_setup(subject, conds, stored, nodes=NODES)
    parts = [bootstrap_resample(setup, k, seed=3, token="job-1") for k in (2, 0, 3)]
    partial = aggregate_bootstrap(json.loads(json.dumps(parts)), requested=4, seed=3)
    assert partial["status"] == "partial" and partial["completed"] == 3
    parts.append(bootstrap_resample(setup, 1, seed=3))
    agg = aggregate_bootstrap(json.loads(json.dumps(parts)), requested=4, seed=3)
    for key in ("contributions", "weights", "by_condition", "phi", "phi_floor", "status"):
        assert agg[key] == whole[key], key
    assert [r["index"] for r in agg["resamples"]] == [0, 1, 2, 3]
    # an interval that is an interval (the resamples differ), around the fit's contribution
    energy = agg["contributions"]["energy"]
    assert energy["low"] < energy["median"] < energy["high"]
    with pytest.raises(ParameterError, match="2 trials"):
        bootstrap_setup(subject, [dataclasses.replace(c, paths=c.paths[:1]) for c in conds], stored)


def test_the_expanded_percentile_level_against_its_closed_form() -> None:
    import math
    from statistics import NormalDist

    from reachlab.ioc.uncertainty.bootstrap import expanded_level

    # Student's t with one degree of freedom is Cauchy: t_p = tan(π (p − ½)), in closed form
    t = math.tan(math.pi * (0.95 - 0.5))
    expected = 2 * NormalDist().cdf(math.sqrt(2) * t) - 1
    assert expanded_level(0.9, 2) == pytest.approx(expected, rel=1e-9)
    # wider for fewer trials, the plain level for many or unknown
    assert expanded_level(0.9, 5) > expanded_level(0.9, 10) > expanded_level(0.9, 40) > 0.9
    assert expanded_level(0.9, 10_000) == pytest.approx(0.9, abs=1e-3)
    assert expanded_level(0.9, None) == 0.9


def test_refits_stopped_by_their_cap_are_counted_and_said() -> None:
    """A refit that hits its iteration cap ends at the best point it reached, not an optimum:
    the report counts such refits and says so, instead of treating every refit as converged."""
    subject = Subject.from_anthropometry(70.0, 1.76)
    truth = weights_vector(weights={"angle_acceleration": 0.1, "energy": 1.0})
    conds, _ = synthetic_conditions(subject, truth, ("P1", "P2"), trials=3, seed=4, nodes=NODES)
    # started away from the truth, so that a one-iteration refit cannot have converged
    fit = run_ioc(subject, conds, method="fast", costs=["angle_acceleration", "energy"],
                  nodes=NODES, max_evaluations=2)  # fmt: skip
    setup = bootstrap_setup(subject, conds, fit, nodes=NODES)
    parts = [bootstrap_resample(setup, k, seed=3, max_iterations=1) for k in range(4)]
    capped = sum(p["status"] == "max_evaluations" for p in parts)
    assert capped > 0
    agg = aggregate_bootstrap(parts, requested=4, seed=3)
    unfinished = sum(p["status"] not in ("converged", "failed") for p in parts)
    assert agg["not_converged"] == unfinished
    assert any(f"{capped} stopped at the iteration cap" in n for n in agg["notes"])
    # all four still give the interval: a capped refit's end is a point it reached
    assert agg["used"] == 4 and agg["status"] == "complete"
