"""The IOC's forward model measures predictions as the recordings are measured: recordings that
went through the real motion analysis (onset/offset trimming included), their planned movements
known, are fitted by the mix that made them, and the reported intervals are the bootstrap's
own (confidence intervals, no bias shift, no hull).

Tiny problems (one or two postures, a few trials, 12 collocation intervals, few resamples);
bench/calibration.py measures coverage at study scale on a second, independent generator.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from reachlab.analysis import analyse_landmarks
from reachlab.arm import POSTURES, Subject
from reachlab.costs import COST_NAMES, weights_vector
from reachlab.ioc import run_ioc
from reachlab.ioc.conditions import conditions_from_trials
from reachlab.ioc.inner import InnerConfig, InnerEvaluator
from reachlab.ioc.measured import Measurement, prediction, solve_measured
from reachlab.ioc.metrics import Phi1
from reachlab.ioc.uncertainty.assess import INTERVAL_RULE, assess
from reachlab.ocp import angles_at, get_solver
from reachlab.synth import RATE_HZ, markers_from_angles, trial_angles

NODES = 12
HYBRID = {"angle_acceleration": 0.1, "energy": 1.0}


@pytest.fixture(scope="module")
def subject() -> Subject:
    return Subject.from_anthropometry(70.0, 1.76)


def _recorded_conditions(subject, weights, postures, trials, seed, noise_mm=0.5, **jitter):
    """Trials drawn as ``reachlab synth`` draws them, read through the motion analysis."""
    solver = get_solver(nodes=NODES)
    rng = np.random.default_rng(seed)
    analysed, labels = [], []
    for name in postures:
        post = POSTURES[name]
        nominal = solver.solve(weights, subject, post.theta, post.duration)
        assert nominal.converged
        for _ in range(trials):
            _, theta = trial_angles(nominal, subject, rng, **{"endpoint_sd": 0.015, **jitter})
            mm = markers_from_angles(subject, theta, rng, noise_mm=noise_mm)
            landmarks = {
                "shoulder": mm[:, 0] / 1e3,
                "elbow": mm[:, 1] / 1e3,
                "finger": mm[:, 3] / 1e3,
            }
            analysed.append(analyse_landmarks(landmarks, RATE_HZ, subject=subject)[0])
            labels.append(name)
    return conditions_from_trials(analysed, labels)


EXACT = {"endpoint_sd": 0.0, "posture_sd_deg": 0.0, "duration_sd": 0.0, "noise_mm": 0.0}


def test_the_measured_prediction_finds_the_planned_start_and_duration(subject) -> None:
    # a noise-free recording of a known movement: the rest posture and planned duration the
    # forward model matches from the measured (trimmed) ones must be the planned ones
    weights = weights_vector(weights=HYBRID)
    post = POSTURES["P4"]
    (cond,) = _recorded_conditions(subject, weights, ("P4",), 1, seed=0, **EXACT)
    # the synthetic markers' 0.5 mm white jitter is the noise the analysis finds (their slow
    # soft-tissue part lies below the 10 Hz cut-off), and the forward model draws it
    noise = cond.measurement.noise_m
    assert cond.measurement == Measurement(rate=RATE_HZ, noise_m=noise)
    assert noise == pytest.approx((5e-4, 5e-4, 5e-4), rel=0.25)
    assert cond.duration < post.duration - 0.03  # the 5 % rule trims the ends
    ev = InnerEvaluator(subject, [cond], [Phi1(cond.paths)], InnerConfig(nodes=NODES))
    sol, path, matched = ev.solve_condition(weights, cond)
    assert matched is not None and matched.matched and sol.converged
    assert np.degrees(np.abs(matched.nuisance.rest - post.theta)).max() < 0.3
    assert matched.nuisance.planned == pytest.approx(post.duration, abs=0.01)
    # the measured prediction is the recording itself, to the generator's error (it samples
    # the 12-interval solution by linear interpolation between collocation points)
    assert np.abs(path - cond.paths[0]).max() < 2e-3
    assert matched.measured.duration == pytest.approx(cond.duration, abs=0.001)


def test_a_planned_duration_the_solver_refuses_ends_the_match(subject) -> None:
    # a measured duration near the solver's 5 s limit needs a longer planned one: no
    # prediction (None), where it must not raise out of a whole study
    solver = get_solver(nodes=NODES)
    cond = dataclasses.make_dataclass("C", ["theta0", "duration", "end_point", "measurement"])(
        POSTURES["P4"].theta, 4.8, None, Measurement()
    )
    w = weights_vector("hybrid")
    got = solve_measured(
        lambda th, dur, end, warm: solver.solve(w, subject, th, dur, warm_start=warm),
        lambda sol, dur, t: angles_at(solver, sol, dur, t),
        subject, cond,
    )  # fmt: skip
    assert got is None
    # the mix's prediction for it is then no prediction to score: the cold solve over the
    # measured duration converges, but it was not measured like the recordings
    sol, _, matched = prediction(
        lambda th, dur, end, warm: solver.solve(w, subject, th, dur, warm_start=warm),
        lambda sol, dur, t: angles_at(solver, sol, dur, t),
        subject, cond,
    )  # fmt: skip
    assert matched is None and sol.t[-1] == pytest.approx(4.8)
    assert not sol.converged and "measured match" in sol.status


def test_the_true_mix_fits_its_own_recordings_only_when_measured_alike(subject) -> None:
    # noise-free recordings of the hybrid: measured alike, the true mix reproduces them to
    # the generator's own sampling error (~2 mm, see above); planned over the trimmed duration
    # from the trimmed start (the forward model before), it misses them by 7-14 mm
    weights = weights_vector(weights=HYBRID)
    conds = _recorded_conditions(subject, weights, ("P2", "P4"), 1, seed=1, **EXACT)
    raw = [dataclasses.replace(c, measurement=None) for c in conds]
    phis = {}
    for label, cs in (("measured", conds), ("raw", raw)):
        ev = InnerEvaluator(subject, cs, [Phi1(c.paths) for c in cs], InnerConfig(nodes=NODES))
        recs = ev.solve_all(weights)
        assert all(r.converged for r in recs)
        phis[label] = float(np.mean([r.phi for r in recs]))
    assert phis["measured"] < 2.5e-3
    assert phis["raw"] > 3 * phis["measured"]


@pytest.mark.slow
def test_the_fit_and_its_confidence_interval_hold_the_truth(subject) -> None:
    # the hybrid with its two costs searched, recordings with trial-to-trial variability: the
    # fit lands within 5 points of the truth, and the reported interval is the bootstrap's
    # percentile interval at its level (nothing merged into it) and holds the truth
    truth = weights_vector(weights=HYBRID)
    costs = ["angle_acceleration", "energy"]
    conds = _recorded_conditions(subject, truth, ("P2", "P4"), trials=4, seed=12)
    ev = InnerEvaluator(subject, conds, [Phi1(c.paths) for c in conds], InnerConfig(nodes=NODES))
    true_mean = np.mean([r.contributions for r in ev.solve_all(truth)], axis=0)
    fit = run_ioc(subject, conds, method="fast", costs=costs, nodes=NODES)
    assert fit.status == "converged"
    for n in costs:
        i = COST_NAMES.index(n)
        assert abs(fit.mean_contributions()[i] - true_mean[i]) < 0.05, (n, fit.mean_contributions())
    out = assess(subject, conds, fit, bootstrap=5, seed=12, processes=2,
                 ioc_options={"nodes": NODES})  # fmt: skip
    unc = out["uncertainty"]
    assert unc["interval_rule"] == INTERVAL_RULE and unc["interval_kind"] == "confidence"
    assert "processing_bias" not in unc
    for n in costs:
        iv = unc["contributions"][n]
        t = true_mean[COST_NAMES.index(n)]
        assert iv["low"] <= t <= iv["high"], (n, iv, t)
        assert iv["high"] - iv["low"] < 0.25  # informative: its width counts


def test_a_prediction_is_measured_with_the_recordings_white_noise(subject) -> None:
    # 40 recordings of one planned movement, each with its own 2 mm white noise on every
    # marker coordinate, through the analysis: their mean measured duration and start are
    # what the noise-aware measurement of the plan predicts (its 16 draws are not theirs);
    # measured without noise, the plan is shorter and starts later than any such average
    from reachlab.arm import elbow, fingertip
    from reachlab.ioc.measured import REST_S, SHOULDER_LAB_M, measure

    solver = get_solver(nodes=NODES)
    post = POSTURES["P4"]
    sol = solver.solve(weights_vector(weights=HYBRID), subject, post.theta, post.duration)
    assert sol.converged

    def angles(t):
        return angles_at(solver, sol, post.duration, t)

    rate, sd = 100.0, 2e-3
    s = np.arange(int(post.duration * rate) + 1) / rate
    th = angles(s)
    rest = round(REST_S * rate)
    th = np.vstack([np.repeat(th[:1], rest, 0), th, np.repeat(th[-1:], rest, 0)])
    zeros = np.zeros(len(th))
    planar = {
        "shoulder": (zeros, zeros),
        "elbow": elbow(subject, th[:, 0]),
        "finger": fingertip(subject, th[:, 0], th[:, 1]),
    }
    rng = np.random.default_rng(7)
    durations, starts = [], []
    for _ in range(40):
        landmarks = {
            role: SHOULDER_LAB_M
            + np.column_stack([zeros, px, py])
            + rng.normal(scale=sd, size=(len(th), 3))
            for role, (px, py) in planar.items()
        }
        a = analyse_landmarks(landmarks, rate, subject=subject, up="z")[0]
        assert a.marker_noise_m["finger"] == pytest.approx(sd, rel=0.2)
        durations.append(a.features.md)
        starts.append(np.degrees(a.theta0))
    se = np.std(durations) / np.sqrt(len(durations))
    noisy = measure(post.duration, angles, subject, Measurement(rate=rate, noise_m=(sd,) * 3))
    clean = measure(post.duration, angles, subject, Measurement(rate=rate))
    assert abs(noisy.duration - np.mean(durations)) < 3 * se + 0.002
    assert np.mean(durations) - clean.duration > 4 * se  # 16 ms here, se 3 ms
    start_se = np.std(starts, axis=0) / np.sqrt(len(starts))
    assert np.all(np.abs(np.degrees(noisy.theta0) - np.mean(starts, axis=0)) < 3 * start_se + 0.05)


def test_a_stored_analysis_carries_its_marker_noise_to_the_comparison(subject) -> None:
    # the model comparison builds its conditions from stored analyses (to_dict): the same
    # measurement, noise included, as the IOC's from the analyses themselves; an analysis
    # stored before the noise was read says nothing of it, and none is drawn
    from reachlab.compare import measured_condition

    solver = get_solver(nodes=NODES)
    post = POSTURES["P4"]
    nominal = solver.solve(weights_vector(weights=HYBRID), subject, post.theta, post.duration)
    rng = np.random.default_rng(5)
    analyses = []
    for _ in range(2):
        _, theta = trial_angles(nominal, subject, rng, endpoint_sd=0.015)
        mm = markers_from_angles(subject, theta, rng, noise_mm=2.0)
        roles = {"shoulder": 0, "elbow": 1, "finger": 3}
        landmarks = {role: mm[:, k] / 1e3 for role, k in roles.items()}
        analyses.append(analyse_landmarks(landmarks, RATE_HZ, subject=subject)[0])
    stored = [a.to_dict() for a in analyses]
    ours = Measurement.of_trials(analyses)
    assert measured_condition("P4", stored).measurement == ours
    assert min(ours.noise_m) > 3e-4
    old = [{k: v for k, v in d.items() if k != "marker_noise_m"} for d in stored]
    assert measured_condition("P4", old).measurement.noise_m == (0.0, 0.0, 0.0)


def test_a_search_that_stalls_is_never_reported_worse_than_a_cost_alone(subject) -> None:
    # a search cut to one trust-region step ends near its start; every cost alone is then
    # scored and the search resumed from the best: the fit ends at least as good as each pure
    # cost solved from scratch (a pure energy draw of the second generator had stalled,
    # "converged", at Φ = 125 mm with energy alone at 6 mm)
    conds = _recorded_conditions(
        subject, weights_vector(weights={"energy": 1.0}), ("P2", "P4"), 2, seed=3
    )
    fit = run_ioc(subject, conds, nodes=NODES, max_evaluations=1, costs=COST_NAMES)
    ev = InnerEvaluator(subject, conds, [Phi1(c.paths) for c in conds], InnerConfig(nodes=NODES))
    alone = {
        name: float(np.mean([r.phi for r in ev.solve_all(weights_vector(weights={name: 1.0}))]))
        for name in COST_NAMES
    }
    assert fit.phi <= min(alone.values()) * 1.01, (fit.phi, alone)
    assert any("alone fitted better than the search's end" in n for n in fit.notes), fit.notes


def test_the_measured_fit_of_a_mix_does_not_depend_on_the_way_there(subject) -> None:
    # Φ(α) must be a function of α: reached cold, or warm from a mix with 0.7x or 1.4x the
    # energy weight, the measured match may leave a slack in the planned duration, which moves an
    # energy mix's path (3-5 mm per 10 ms).  At 2 ms of slack Φ moved by up to 2.9 % here, a free
    # play per condition the outer search exploited; at 0.2 ms by under 0.3 %.
    weights = weights_vector(weights={"angle_jerk": 1.0, "energy": 600.0})
    conds = _recorded_conditions(subject, weights, ("P2", "P3"), 3, seed=1, noise_mm=2.0)

    metrics = [Phi1(c.paths) for c in conds]
    energy = np.arange(len(COST_NAMES)) == COST_NAMES.index("energy")
    cold = InnerEvaluator(subject, conds, metrics, InnerConfig(nodes=NODES)).solve_all(weights)
    for factor in (0.7, 1.4):
        ev = InnerEvaluator(subject, conds, metrics, InnerConfig(nodes=NODES))
        ev.solve_all(np.where(energy, factor, 1.0) * weights)
        warm = ev.solve_all(weights)
        for a, b in zip(cold, warm, strict=True):
            assert b.phi == pytest.approx(a.phi, rel=0.01), (factor, a.name, a.phi, b.phi)
