"""Onset/offset rules and the notes on unusual reaches, against constructed speeds and
synthetic reaches whose sub-movements are known in closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest
from mocap_synth import min_jerk
from scipy.signal import butter, filtfilt

from reachlab.analysis import analyse_landmarks
from reachlab.arm import Subject, elbow, inverse_kinematics
from reachlab.errors import ParameterError
from reachlab.onset import bounds_notes, movement_bounds, white_noise_sd

RATE = 100.0
SUBJECT = Subject.from_anthropometry(70.0, 1.75, upper_arm_length=0.31, forearm_hand_length=0.44)
SHOULDER = np.array([0.1, 0.2, 1.4])


def reach(strokes: list[tuple[float, float, tuple[float, float]]], length: float) -> dict:
    """Fingertip through min-jerk strokes (start time s, duration s, planar displacement m) from
    (0.15, -0.45), in a vertical sagittal plane (lab Y forward, Z up); elbow by the arm's IK."""
    t = np.arange(round(length * RATE) + 1) / RATE
    hand = np.tile([0.15, -0.45], (len(t), 1))
    for t0, dur, step in strokes:
        hand = hand + np.outer(min_jerk((t - t0) / dur), step)
    th1, _ = inverse_kinematics(SUBJECT.params(), hand[:, 0], hand[:, 1])
    ex, ey = elbow(SUBJECT.params(), th1)

    def lift(p: np.ndarray) -> np.ndarray:
        return SHOULDER + np.column_stack([np.zeros(len(p)), p[:, 0], p[:, 1]])

    return {
        "shoulder": np.repeat(SHOULDER[None], len(t), axis=0),
        "elbow": lift(np.column_stack([ex, ey])),
        "finger": lift(hand),
    }


def u_at(f: float) -> float:
    """Normalised time where a min-jerk speed 30u²(1−u)² first reaches f × its peak."""
    return (1 - math.sqrt(1 - math.sqrt(f))) / 2


def bound_notes(notes: list[str]) -> list[str]:
    keys = ("ambiguous", "sub-movement", "speed peaks", "in motion")
    return [n for n in notes if any(k in n for k in keys)]


def test_movement_bounds_in_whole_frames():
    speed = np.array([0, 0, 1, 3, 10, 3, 1, 0, 0], dtype=float)
    # the first and last frames at or above 2 (= 0.2 × 10), not the interpolated crossings
    assert movement_bounds(speed, 10.0, 0.2, frames=True) == (0.3, 0.5)
    # a speed above the level at the recording's ends: its first and last frames
    assert movement_bounds(speed[3:6], 10.0, 0.2, frames=True) == (0.0, 0.2)


def test_a_single_stroke_has_no_bounds_notes():
    result, _ = analyse_landmarks(reach([(0.6, 0.7, (0.4, 0.35))], 1.9), RATE)
    assert bound_notes(result.notes) == []
    assert result.onset_rule == "paper" and result.to_dict()["onset_rule"] == "paper"


def test_a_second_stroke_after_a_stop_is_a_sub_movement_after_the_offset():
    # stroke 1 in 0.5 s; after a 0.15 s stop, stroke 2, 0.3 × as long a path, in 0.3 s
    t1, pause, t2, step = 0.5, 0.15, 0.3, np.array([0.3, 0.1])
    result, _ = analyse_landmarks(
        reach([(0.5, t1, step), (0.5 + t1 + pause, t2, 0.3 * step)], 2.2), RATE
    )
    assert result.features.md == pytest.approx(t1 * (1 - 2 * u_at(0.05)), abs=0.01)
    (note,) = bound_notes(result.notes)
    assert note.startswith("sub-movement after the offset")
    # 1.875 D/T peaks: the second is (0.3/0.3)/(1/0.5) = 50 % of the first
    assert "to 50 % of the peak" in note
    # it reaches 5 % of the first peak (10 % of its own) this long after the offset
    gap = (t1 + pause + t2 * u_at(0.10)) - t1 * (1 - u_at(0.05))
    assert float(note.split(": ")[1].split(" s ")[0]) == pytest.approx(gap, abs=0.02)


def test_overlapping_strokes_are_two_speed_peaks_within_the_movement():
    # the second stroke starts before the first ends: the speed dips but never stops
    result, _ = analyse_landmarks(
        reach([(0.5, 0.5, (0.3, 0.1)), (0.85, 0.5, (0.2, 0.2))], 2.0), RATE
    )
    (note,) = bound_notes(result.notes)
    assert note.startswith("2 speed peaks within the movement")
    times = [float(x) for x in note.split("(at ")[1].split(" s from")[0].split(", ")]
    # each stroke peaks at its middle; the sum of the two shifts them apart a little
    assert times[1] - times[0] == pytest.approx(0.35, abs=0.06)


def test_a_recording_that_starts_in_motion_says_so():
    full = reach([(0.3, 0.7, (0.4, 0.35))], 1.6)
    cut = {k: v[45:] for k, v in full.items()}  # from 0.15 s into the stroke
    result, _ = analyse_landmarks(cut, RATE)
    assert result.onset_s == 0.0
    assert any(n.startswith("the recording starts in motion") for n in result.notes)


def test_ue_adl_rule_is_the_databases_speed_and_whole_frames():
    series = reach([(0.6, 0.7, (0.4, 0.35))], 1.9)
    paper, _ = analyse_landmarks(series, RATE)
    db, _ = analyse_landmarks(series, RATE, onset_rule="ue-adl")
    # the database's definition, computed independently: 4th-order 2.24 Hz Butterworth
    # (transfer-function form, filtfilt) on the raw fingertip, central differences, first and
    # last frames at or above 5 % of the peak
    b, a = butter(4, 2.24 / (RATE / 2))
    v = np.linalg.norm(np.gradient(filtfilt(b, a, series["finger"], axis=0), axis=0), axis=1)
    frames = np.flatnonzero(v >= 0.05 * v.max())
    assert (db.onset_s, db.offset_s) == pytest.approx((frames[0] / RATE, frames[-1] / RATE))
    assert db.features.md * RATE == pytest.approx(round(db.features.md * RATE))
    # heavier smoothing spreads and lowers the speed profile
    assert db.features.md > paper.features.md + 0.02
    assert db.bounds_speed.max() < paper.finger_speed_lab.max()
    # the analysed trajectory keeps the paper's filter: same path, longer window
    assert db.features.pv == pytest.approx(paper.features.pv, rel=1e-3)
    with pytest.raises(ParameterError):
        analyse_landmarks(series, RATE, onset_rule="database")
    with pytest.raises(ParameterError):
        analyse_landmarks(series, RATE, onset_rule="ue-adl", onset_from="shoulder")


def test_ambiguous_bounds_on_constructed_speeds():
    t = np.arange(200) / RATE
    bell = np.exp(-(((t - 1.0) / 0.15) ** 2))  # peak 1 at 1.0 s
    # a hump to 6 % with a dip to 2 % before the rise: the 5 % level is crossed twice
    hump = bell + 0.06 * np.exp(-(((t - 0.45) / 0.04) ** 2))
    onset, offset = movement_bounds(hump, RATE, 0.05, frames=True)
    first_hump_frame = np.flatnonzero(hump[: round(0.6 * RATE)] >= 0.05)[-1]
    notes = bounds_notes(hump, RATE, 0.05, onset, offset, ambiguity_window=0.5)
    (note,) = notes
    assert note.startswith(f"ambiguous onset: {onset - first_hump_frame / RATE:.2f} s before it")
    assert "up to 6 % of the peak" in note
    assert bounds_notes(hump, RATE, 0.05, onset, offset) == []  # only asked for in that mode
    # a plateau at the level for 0.2 s before the rise: the crossing time is uncertain
    # a creep at 5.2 % from 0.5 s until the bell takes over: within 25 % of the level (4 to
    # 6.25 %) from 0.5 s until the bell passes 6.25 % at 1 − 0.15 √ln 16 s
    plateau = np.where((t >= 0.5) & (t < 1.0), np.maximum(bell, 0.052), bell)
    onset, offset = movement_bounds(plateau, RATE, 0.05, frames=True)
    assert onset == 0.5
    (note,) = bounds_notes(plateau, RATE, 0.05, onset, offset, ambiguity_window=0.25)
    assert note.startswith("ambiguous onset: the speed stays within 25 % of the 5 % level")
    span = 1 - 0.15 * math.sqrt(math.log(16)) - 0.5
    assert float(note.split(" for ")[1].split(" s ")[0]) == pytest.approx(span, abs=0.015)


@pytest.mark.parametrize("rate", [100.0, 200.0])
@pytest.mark.parametrize("sd", [0.0005, 0.002])
def test_the_white_noise_on_a_marker_is_read_from_the_low_pass_residual(rate, sd) -> None:
    # a min-jerk reach (nothing above the cut-off) plus white noise of a known sd: the residual
    # of the 10 Hz filtfilt, scaled by its share of a white spectrum, gives the sd back; the
    # noise-free reach gives next to nothing
    t = np.arange(round(1.6 * rate)) / rate
    path = np.outer(min_jerk((t - 0.4) / 0.7), [0.0, 0.30, 0.25]) + np.array([0.1, 0.2, 1.0])
    noisy = path + np.random.default_rng(3).normal(scale=sd, size=path.shape)
    assert white_noise_sd(noisy, rate, 10.0) == pytest.approx(sd, rel=0.12)
    assert white_noise_sd(path, rate, 10.0) < 1e-6
