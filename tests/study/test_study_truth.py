"""A synthetic subject's true contributions are those of its planned movements: the generating
mix predicted as its recordings are measured recovers the generating durations (Table 2's), not
the trimmed measured ones."""

from __future__ import annotations

import pytest

from reachlab.arm import POSTURES, Subject
from reachlab.compare import measured_condition
from reachlab.costs import COST_NAMES, weights_vector
from reachlab.ocp import get_solver
from reachlab.study import _true_contributions
from tests.tiny_subject import analysed_by_condition, tiny_study

pytestmark = pytest.mark.slow


def test_true_contributions_are_those_of_the_generating_durations(tmp_path) -> None:
    tiny = tiny_study(tmp_path)
    rec = tiny["record"]
    subject = Subject.from_anthropometry(rec["mass"], rec["height"])
    trials = analysed_by_condition(tiny, subject)
    conds = [measured_condition(n, ts) for n, ts in trials.items()]
    truth = _true_contributions(subject, conds, rec["weights"], "bar", "phi1")
    assert truth["converged"]
    for c in conds:
        generated = POSTURES[c.name].duration  # synth plans every posture over Table 2's mean
        assert c.duration < generated - 0.02  # what the 5 % rule measured
        # three trials, each time-scaled by N(1, 0.03 s / T): their mean within ~2.5 sd
        assert truth["planned"][c.name]["planned_duration"] == pytest.approx(generated, abs=0.03)
    # synth's own contributions, of the nominal movement at that duration: nearer than those
    # of the mix planned over the trimmed duration from the trimmed start (the study before)
    solver = get_solver()
    alpha = weights_vector(weights=rec["weights"])
    gap_now = gap_trimmed = 0.0
    for c in conds:
        optimal = rec["optimal"][c.name]["contributions"]
        trimmed = dict(zip(COST_NAMES, solver.solve(alpha, subject, c.theta0, c.duration)
                           .contributions, strict=True))  # fmt: skip
        for cost, share in optimal.items():
            # (the trials' start postures scatter by 2° around the nominal one)
            assert truth["contributions"][c.name][cost] == pytest.approx(share, abs=0.03)
            gap_now += abs(truth["contributions"][c.name][cost] - share)
            gap_trimmed += abs(trimmed[cost] - share)
    assert gap_now < gap_trimmed
