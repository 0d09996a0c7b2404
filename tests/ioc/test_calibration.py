"""Calibration of the reported intervals against known truth, on recordings that went through
the real motion analysis (onset/offset trimming included), and the simulated recording that
estimates the processing's bias.

Tiny problems (two postures, a few trials, 12 collocation intervals, few resamples);
bench/calibration.py measures coverage at study scale.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from reachlab.analysis import analyse_landmarks
from reachlab.arm import POSTURES, Subject
from reachlab.costs import COST_NAMES, PAPER_RESCALING, weights_vector
from reachlab.ioc import run_ioc
from reachlab.ioc.conditions import conditions_from_trials
from reachlab.ioc.excess import ExcessNoise
from reachlab.ioc.metrics import Phi1, time_normalised
from reachlab.ioc.recording import recorded_path
from reachlab.ioc.uncertainty import after_bootstrap, assess, bootstrap, processing_bias
from reachlab.ocp import get_solver
from reachlab.synth import RATE_HZ, markers_from_angles, trial_angles

NODES = 12


@pytest.fixture(scope="module")
def subject() -> Subject:
    return Subject.from_anthropometry(70.0, 1.76)


def _recorded_conditions(subject, weights, postures, trials, seed):
    """Trials drawn as ``reachlab synth`` draws them, read through the motion analysis."""
    solver = get_solver(nodes=NODES)
    rng = np.random.default_rng(seed)
    analysed, labels = [], []
    for name in postures:
        post = POSTURES[name]
        nominal = solver.solve(weights, subject, post.theta, post.duration)
        assert nominal.converged
        for _ in range(trials):
            _, theta = trial_angles(nominal, subject, rng, endpoint_sd=0.015)
            mm = markers_from_angles(subject, theta, rng)
            landmarks = {
                "shoulder": mm[:, 0] / 1e3,
                "elbow": mm[:, 1] / 1e3,
                "finger": mm[:, 3] / 1e3,
            }
            analysed.append(analyse_landmarks(landmarks, RATE_HZ, subject=subject)[0])
            labels.append(name)
    return conditions_from_trials(analysed, labels)


def test_the_simulated_recording_finds_the_planned_start_and_duration(subject) -> None:
    # a noise-free recording of a known movement: its rest posture and planned duration are
    # what the fixed point must find from the measured (trimmed) ones
    solver = get_solver(nodes=NODES)
    weights = weights_vector("hybrid")
    post = POSTURES["P4"]
    planned = solver.solve(weights, subject, post.theta, post.duration)
    rng = np.random.default_rng(0)
    _, theta = trial_angles(planned, subject, rng, endpoint_sd=0.0, posture_sd_deg=0.0,
                            duration_sd=0.0)  # fmt: skip
    mm = markers_from_angles(subject, theta, rng, noise_mm=0.0)
    lm = {"shoulder": mm[:, 0] / 1e3, "elbow": mm[:, 1] / 1e3, "finger": mm[:, 3] / 1e3}
    measured = analyse_landmarks(lm, RATE_HZ, subject=subject)[0]
    assert measured.features.md < post.duration - 0.03  # the 5 % rule trims the ends

    def solve(theta0, duration, warm):
        return solver.solve(weights, subject, theta0, duration, warm_start=warm)

    rec = recorded_path(solve, subject, measured.theta0, measured.features.md)
    assert rec is not None and rec.matched
    assert np.degrees(np.abs(rec.rest_theta - post.theta)).max() < 0.3
    assert rec.planned_duration == pytest.approx(post.duration, abs=0.015)
    # and the analysed path is the recording's (0.5 mm of marker jitter was added to it)
    assert np.abs(rec.path - measured.hand).max() < 2e-3


def test_a_planned_duration_the_solver_refuses_ends_the_simulated_recording(subject) -> None:
    # a measured duration near the solver's 5 s limit needs a longer planned one: that
    # condition has no simulated recording (None), where it used to raise out of a whole study
    solver = get_solver(nodes=NODES)
    post = POSTURES["P4"]

    def solve(theta0, duration, warm):
        return solver.solve(weights_vector("hybrid"), subject, theta0, duration, warm_start=warm)

    assert recorded_path(solve, subject, post.theta, 4.8) is None


@pytest.mark.slow
def test_reported_intervals_cover_the_truth_of_analysed_recordings(subject) -> None:
    # the hybrid with its two costs searched, three independent data sets from one posture:
    # the reported interval must hold the true mean contribution in at least two of them per
    # cost (the plain percentile interval holds it in one: the trimming biases the fit)
    truth = weights_vector(weights={"angle_acceleration": 0.1, "energy": 1.0})
    solver = get_solver(nodes=NODES)
    covered = {n: 0 for n in ("angle_acceleration", "energy")}
    for seed in (11, 12, 13):
        conds = _recorded_conditions(subject, truth, ("P2",), trials=4, seed=seed)
        true_mean = np.mean(
            [solver.solve(truth, subject, c.theta0, c.duration).contributions for c in conds],
            axis=0,
        )
        fit = run_ioc(subject, conds, method="fast", costs=list(covered), nodes=NODES)
        out = assess(
            subject, conds, fit, bootstrap=4, seed=seed, processes=2, ioc_options={"nodes": NODES}
        )
        unc = out["uncertainty"]
        assert unc["processing_bias"]["status"] in ("complete", "partial")
        assert unc["intervals_include"] == ["bootstrap", "processing_bias"]
        for n in covered:
            iv = unc["contributions"][n]
            t = true_mean[COST_NAMES.index(n)]
            covered[n] += iv["low"] <= t <= iv["high"]
            # the reported interval holds the percentile one and says something
            assert iv["low"] <= iv["percentile_low"] <= iv["percentile_high"] <= iv["high"]
            assert iv["low"] <= fit.mean_contributions()[COST_NAMES.index(n)] <= iv["high"]
            assert iv["high"] - iv["low"] < 0.5
    assert all(c >= 2 for c in covered.values()), covered


@pytest.mark.slow
def test_the_profile_floor_holds_the_processing_gap_of_the_true_pure_cost(subject) -> None:
    # pure angle jerk, recorded through the motion analysis: the trimming makes it fit as
    # 25–40 % angle jerk, and Φ of the truth is further above the optimum than the noise floor
    # plus the processing gap at α*; the gaps at the pure costs (vertex_gaps) must enter the
    # profile's floor, and then the truth is a mix the data cannot reject
    truth = weights_vector("angle_jerk")
    costs = ["angle_jerk", "angle_acceleration"]
    conds = _recorded_conditions(subject, truth, ("P2",), trials=4, seed=21)
    solver = get_solver(nodes=NODES)
    sols = [solver.solve(truth, subject, c.theta0, c.duration) for c in conds]
    phi_true = float(
        np.mean([Phi1(c.paths).errors(time_normalised(s.t, s.hand)).phi
                 for c, s in zip(conds, sols, strict=True)])
    )  # fmt: skip
    true_aj = float(
        np.mean([s.contributions for s in sols], axis=0)[COST_NAMES.index("angle_jerk")]
    )
    fit = run_ioc(subject, conds, method="fast", costs=costs, nodes=NODES)
    unc = bootstrap(subject, conds, fit, 4, seed=21, processes=2, nodes=NODES)
    out = after_bootstrap(subject, conds, fit, unc, profile=True, processes=2, nodes=NODES)
    ident, rep = out["identifiability"], out["uncertainty"]
    assert ident["status"] == "complete"
    # the premise: with the gap at α* only, the truth lay outside the profile's set
    at_optimum = fit.phi + ident["phi_floor_noise"] + ident["phi_floor_processing_at_optimum"]
    assert phi_true > at_optimum
    # the angle-jerk vertex's gap against an independent measurement: noise-free recordings
    # of pure angle jerk in these conditions made here, and Φ1 there of pure angle jerk and
    # of one mix with angle acceleration (at the paper's rescaling, equal rescaled weights)
    gaps = ident["phi_floor_processing_vertices"]
    r = PAPER_RESCALING.astype(float)
    mix = np.zeros(len(COST_NAMES))
    aj, aa = COST_NAMES.index("angle_jerk"), COST_NAMES.index("angle_acceleration")
    mix[aj], mix[aa] = r[aj], r[aa]
    phi_vertex, phi_mix = [], []
    for c, sol in zip(conds, sols, strict=True):
        rec = recorded_path(
            lambda th, dur, warm: solver.solve(truth, subject, th, dur, warm_start=warm),
            subject, c.theta0, c.duration,
        )  # fmt: skip
        assert rec is not None
        own = Phi1([rec.path])
        phi_vertex.append(own.errors(time_normalised(sol.t, sol.hand)).phi)
        other = solver.solve(mix, subject, c.theta0, c.duration)
        phi_mix.append(own.errors(time_normalised(other.t, other.hand)).phi)
    seen = float(np.mean(phi_vertex) - np.mean(phi_mix))
    assert seen > 0  # the trimming alone makes pure angle jerk fit worse than that mix
    assert gaps["angle_jerk"] >= 0.95 * seen
    # and no less than the plain refit from the vertex finds (processing_bias of a fit there)
    at_vertex = dataclasses.replace(fit, weights=truth.astype(float), fixed="angle_jerk")
    assert gaps["angle_jerk"] >= processing_bias(subject, conds, at_vertex, nodes=NODES)["phi_gap"]
    assert ident["phi_floor_processing"] == pytest.approx(
        max(ident["phi_floor_processing_at_optimum"], *gaps.values())
    )
    # the pure costs whose simulated recordings did not match are named, and only those
    vertices = rep["processing_bias"]["vertices"]["vertices"]
    assert ident["phi_floor_processing_unmatched"] == sorted(
        n for n, v in vertices.items() if not v["conditions_matched"]
    )
    assert ident["phi_threshold"] == pytest.approx(
        fit.phi + ident["phi_floor_noise"] + ident["phi_floor_processing"]
    )
    # the noise term at α* is the bootstrap's floor, recomputed from α*'s own paths
    noise = ExcessNoise.from_uncertainty(unc, fit.phi)
    assert ident["noise_per_mix"] and noise is not None
    score = noise.scorer(conds)
    at_fit = [solver.solve(fit.weights, subject, c.theta0, c.duration) for c in conds]
    hands_fit = [time_normalised(s.t, s.hand) for s in at_fit]
    # (up to how well this solve reproduces the fit's Φ*: every term moves with it)
    phi_here = float(
        np.mean([Phi1(c.paths).errors(h).phi for c, h in zip(conds, hands_fit, strict=True)])
    )
    slack = 3 * abs(phi_here - fit.phi) + 1e-9
    assert score(hands_fit) == pytest.approx(ident["phi_floor_noise"], abs=slack)
    # and now the truth is inside: its Φ under its own threshold, its share in the range
    own = (
        fit.phi
        + ident["phi_floor_processing"]
        + score([time_normalised(s.t, s.hand) for s in sols])
    )
    assert phi_true <= own
    iv = rep["contributions"]["angle_jerk"]
    assert iv["low"] <= true_aj <= iv["high"]
    assert ident["angle_jerk"]["max"] >= true_aj - 0.02
