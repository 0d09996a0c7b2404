"""Motion analysis against closed forms: a straight minimum-jerk reach, condition summaries,
and the ANOVA/Scheffé statistics against their textbook formulas."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from mocap_synth import min_jerk, plane_basis
from scipy import stats

from reachlab.analysis import analyse_landmarks, load_trial
from reachlab.arm import BAR_FRACTION, Subject, elbow, inverse_kinematics
from reachlab.errors import ParameterError
from reachlab.io import write_c3d
from reachlab.onset import movement_bounds
from reachlab.stats import posture_anova, posture_anova_from_trials
from reachlab.summary import delta_paths, summarise_condition

L1, L2 = 0.31, 0.44
SUBJECT = Subject.from_anthropometry(70.0, 1.75, upper_arm_length=L1, forearm_hand_length=L2)


def straight_reach(start, end, duration=0.7, rest=0.6, rate=100.0, tilt=8.0, yaw=-15.0):
    """Fingertip on a straight line with a minimum-jerk time course; elbow by the arm's IK."""
    n = round((2 * rest + duration) * rate) + 1
    t = np.arange(n) / rate
    s = min_jerk((t - rest) / duration)
    hand = np.asarray(start) + np.outer(s, np.subtract(end, start))
    th1, th2 = inverse_kinematics(SUBJECT.params(), hand[:, 0], hand[:, 1])
    ex, ey = elbow(SUBJECT.params(), th1)
    fwd, up = plane_basis(tilt, yaw)
    shoulder = np.array([0.1, 0.2, 1.4])
    lift = lambda p: shoulder + np.outer(p[:, 0], fwd) + np.outer(p[:, 1], up)  # noqa: E731
    return {
        "shoulder": np.repeat(shoulder[None], n, axis=0),
        "elbow": lift(np.column_stack([ex, ey])),
        "finger": lift(hand),
        "theta": np.column_stack([th1, th2]),
        "rate": rate,
    }


def expected_window(f: float) -> tuple[float, float]:
    """Normalised times where a min-jerk speed 30u²(1−u)² crosses f × its peak 30/16."""
    u0 = (1 - math.sqrt(1 - math.sqrt(f))) / 2
    return u0, 1 - u0


@pytest.mark.parametrize("threshold", [0.05, 0.03, 0.10])
def test_min_jerk_reach_features_match_closed_form(threshold):
    start, end, T = (0.15, -0.45), (0.55, -0.10), 0.7
    reach = straight_reach(start, end, duration=T)
    result, _ = analyse_landmarks(
        {k: reach[k] for k in ("shoulder", "elbow", "finger")},
        reach["rate"],
        subject=SUBJECT,
        threshold=threshold,
        bar_distance=BAR_FRACTION * SUBJECT.L,
    )
    u0, u1 = expected_window(threshold)
    D = math.dist(start, end)
    f = result.features
    # frame-rate differentiation and linear crossing interpolation: within half a frame
    assert f.md == pytest.approx(T * (u1 - u0), abs=0.005)
    assert result.onset_s == pytest.approx(0.6 + T * u0, abs=0.005)
    np.testing.assert_allclose(result.theta0, result.theta[0])
    assert f.pv == pytest.approx(1.875 * D / T, rel=2e-3)
    assert f.tpv == pytest.approx(0.5, abs=0.01)
    cd = D * (min_jerk(np.array(u1)) - min_jerk(np.array(u0)))
    assert f.cd == pytest.approx(cd, rel=5e-3)
    assert f.vpeak_vmean == pytest.approx(1.875 * D / T / (cd / f.md), rel=5e-3)
    assert f.mv_deg == pytest.approx(
        math.degrees(math.atan2(end[1] - start[1], end[0] - start[0])), abs=0.05
    )
    assert abs(f.sipc) < 1e-3  # straight path
    end_pt = np.asarray(start) + (np.subtract(end, start)) * min_jerk(np.array(u1))
    assert (f.end_x, f.end_y) == pytest.approx(tuple(end_pt), abs=2e-3)
    assert f.rp == pytest.approx(end_pt[1] / SUBJECT.L, abs=3e-3)
    assert f.constant_error == pytest.approx(abs(end_pt[0] - BAR_FRACTION * SUBJECT.L), abs=2e-3)
    assert result.segment_lengths["upper_arm"] == pytest.approx(L1, rel=1e-6)
    assert result.segment_lengths["forearm_hand"] == pytest.approx(L2, rel=1e-6)
    assert result.plane["tilt_deg"] == pytest.approx(8.0, abs=1e-6)
    # joint angles follow the arm's own IK; θ0 is the start posture
    assert result.theta[0] == pytest.approx(
        [
            np.interp(result.onset_s, np.arange(len(reach["theta"])) / 100, reach["theta"][:, k])
            for k in (0, 1)
        ],
        abs=2e-3,
    )
    assert len(result.t) == 200 and result.t[0] == 0.0
    assert result.t[-1] == pytest.approx(f.md)


def test_onset_from_lab_or_shoulder_speed():
    reach = straight_reach((0.15, -0.45), (0.55, -0.10))
    series = {k: reach[k] for k in ("shoulder", "elbow", "finger")}
    lab, _ = analyse_landmarks(series, 100.0, onset_from="lab")
    rel, _ = analyse_landmarks(series, 100.0, onset_from="shoulder")
    assert lab.features.md == pytest.approx(rel.features.md)  # a still shoulder: the same
    np.testing.assert_allclose(lab.finger_speed_lab, lab.speed, rtol=1e-6, atol=1e-6)
    # the trunk carries the shoulder forward as the hand stops: the relative speed
    # sees a movement back, the lab speed does not
    drift = np.clip((np.arange(len(reach["finger"])) / 100 - 1.15) / 0.5, 0, 1)[:, None]
    moved = {k: v + 0.1 * drift * np.array([0, 1.0, 0]) for k, v in series.items()}
    moved["finger"] = series["finger"]
    lab, _ = analyse_landmarks(moved, 100.0, onset_from="lab")
    rel, _ = analyse_landmarks(moved, 100.0, onset_from="shoulder")
    assert lab.features.md == pytest.approx(0.7 * 0.881, abs=0.01)
    assert rel.features.md > lab.features.md + 0.1
    with pytest.raises(ParameterError):
        analyse_landmarks(series, 100.0, onset_from="hip")


def test_movement_bounds_interpolates_crossings():
    speed = np.array([0, 0, 1, 3, 10, 3, 1, 0, 0], dtype=float)
    onset, offset = movement_bounds(speed, 10.0, 0.2)
    assert onset == pytest.approx((2 + (2 - 1) / (3 - 1)) / 10)  # crosses 2 between frames 2, 3
    assert offset == pytest.approx((5 + (3 - 2) / (3 - 1)) / 10)


def test_load_trial_from_a_file_and_json(tmp_path):
    reach = straight_reach((0.1, -0.5), (0.6, 0.05))
    pos = np.stack([reach["shoulder"], reach["elbow"], reach["finger"]], axis=1)
    path = write_c3d(tmp_path / "reach.c3d", ["ACRO_tip", "EPICl", "INDEX"], pos, 100.0)
    result = load_trial(path, subject=SUBJECT)
    assert result.marker_map["shoulder"].startswith("ACRO_tip")
    assert result.marker_map["finger"].startswith("INDEX")
    d = json.loads(json.dumps(result.to_dict(), allow_nan=False))
    assert len(d["trajectory"]["hand"]) == 200 and len(d["trajectory"]["hand"][0]) == 2
    assert d["features"]["constant_error"] is None  # no bar given
    assert d["segment_lengths"]["anthropometric_upper_arm"] == pytest.approx(L1)


def _trial(end_y: float):
    reach = straight_reach((0.15, -0.45), (0.6, end_y))
    result, _ = analyse_landmarks(
        {k: reach[k] for k in ("shoulder", "elbow", "finger")}, 100.0, subject=SUBJECT
    )
    return result


def test_condition_summary_variable_error_and_ci():
    trials = [_trial(y) for y in (-0.05, 0.0, 0.04, 0.1, 0.02)]
    summary = summarise_condition(trials, arm_length=SUBJECT.L)
    ends = np.array([tr.hand[-1] for tr in trials])
    centre = ends.mean(axis=0)
    assert summary.variable_error == pytest.approx(np.sqrt(((ends - centre) ** 2).sum(1).mean()))
    reach = 2 * SUBJECT.L * math.sqrt(1 - 0.85**2)
    assert summary.consistency_index == pytest.approx(np.std(ends[:, 1], ddof=1) / reach)
    np.testing.assert_allclose(summary.mean_path, np.mean([tr.hand for tr in trials], axis=0))
    assert summary.mean_features["md"] == pytest.approx(np.mean([tr.features.md for tr in trials]))
    json.dumps(summary.to_dict(), allow_nan=False)
    with pytest.raises(ParameterError):
        summarise_condition([])


def test_anova_and_scheffe_match_the_textbook_formulas():
    rng = np.random.default_rng(7)
    groups = {
        f"P{i + 1}": rng.normal(mu, 0.02, 8) for i, mu in enumerate([0.70, 0.71, 0.78, 0.74, 0.70])
    }
    res = posture_anova(groups, "md")
    values = list(groups.values())
    k, N = len(values), sum(len(v) for v in values)
    grand = np.concatenate(values).mean()
    ssb = sum(len(v) * (v.mean() - grand) ** 2 for v in values)
    ssw = sum(((v - v.mean()) ** 2).sum() for v in values)
    msw = ssw / (N - k)
    F = (ssb / (k - 1)) / msw
    assert res.f == pytest.approx(F) and res.p == pytest.approx(stats.f.sf(F, k - 1, N - k))
    assert (res.df_between, res.df_within) == (k - 1, N - k)
    names = list(groups)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            va, vb = groups[a], groups[b]
            fs = (va.mean() - vb.mean()) ** 2 / (msw * (1 / len(va) + 1 / len(vb)) * (k - 1))
            assert res.posthoc[a][b] == pytest.approx(stats.f.sf(fs, k - 1, N - k), rel=1e-6)
    assert ("P1", "P3") in res.different_pairs() and ("P1", "P5") not in res.different_pairs()
    with pytest.raises(ParameterError):
        posture_anova({"P1": [1.0, 2.0]})


def test_delta_paths_between_trials_is_the_polygon_area():
    a, b = _trial(0.0), _trial(0.1)
    # two straight paths: the area between them is the quadrilateral of their end points
    x, y = np.array([a.hand[0], a.hand[-1], b.hand[-1], b.hand[0]]).T
    area = 0.5 * abs(x @ np.roll(y, -1) - y @ np.roll(x, -1))
    assert delta_paths(a, b) == pytest.approx(area, rel=2e-3)
    assert delta_paths(a, a.hand) == pytest.approx(0.0, abs=1e-12)


def test_anova_from_trials_averages_per_subject():
    trials = []
    for subject, shift in (("S1", 0.0), ("S2", 0.01), ("S3", -0.01)):
        for posture, y in (("P1", -0.05), ("P2", 0.1)):
            for k in range(2):
                trials.append((subject, posture, _trial(y + shift + 0.002 * k)))
    res = posture_anova_from_trials(trials, "end_y")
    assert res.n == {"P1": 3, "P2": 3}  # one mean per subject, not one value per trial
    mean_p1 = np.mean([t.features.end_y for s, p, t in trials if p == "P1"])
    assert res.means["P1"] == pytest.approx(mean_p1)
    assert res.significant
    with pytest.raises(ParameterError):
        posture_anova_from_trials(trials, "no_such_feature")
