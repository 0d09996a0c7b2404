"""The synthetic protocol: the files it writes read back, through the real readers and motion
analysis, as the movements that were planned (start posture, end point, duration)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from reachlab.analysis import load_trial
from reachlab.arm import POSTURES, Subject
from reachlab.synth import MASS_MEAN, MASS_SD, draw_subjects, write_study


def test_subjects_follow_the_papers_sample_and_two_in_twenty_are_atypical() -> None:
    subjects = draw_subjects(20, seed=3)
    assert sum(s.atypical for s in subjects) == 2
    assert all("energy" not in s.weights for s in subjects if s.atypical)
    assert all(s.weights["energy"] == 1.0 for s in subjects if not s.atypical)
    masses = np.array([s.mass for s in draw_subjects(2000, seed=4)])
    assert abs(masses.mean() - MASS_MEAN) < 4 * MASS_SD / np.sqrt(2000)
    assert abs(masses.std() - MASS_SD) < 0.1 * MASS_SD


@pytest.mark.parametrize("fmt", ["trc", "c3d"])
def test_written_trials_read_back_as_the_planned_movements(tmp_path: Path, fmt: str) -> None:
    manifest = write_study(tmp_path, n_subjects=1, trials=3, postures=("P1", "P4"), fmt=fmt, seed=2)
    assert json.loads((tmp_path / "study.json").read_text()) == manifest
    assert len(manifest["trials"]) == 6
    record = manifest["subjects"][0]
    subject = Subject.from_anthropometry(record["mass"], record["height"])
    for trial in manifest["trials"]:
        analysis = load_trial(tmp_path / trial["file"], subject=subject)
        posture = POSTURES[trial["condition"]]
        # start posture: 2° sd per joint of planned variability, plus marker error
        assert np.degrees(np.abs(analysis.theta0 - posture.theta)).max() < 8.0
        # end height: 1.5 cm sd along the bar around the generating optimum
        planned_end = record["optimal"][trial["condition"]]["end_y"]
        assert abs(analysis.features.end_y - planned_end) < 0.06
        # the 5 %-of-peak onset/offset cut a little of the planned duration, never add to it
        assert 0.75 * posture.duration < analysis.features.md < 1.15 * posture.duration
        # measured segment lengths are the subject's (markers sit on the joints)
        assert analysis.segment_lengths["upper_arm"] == pytest.approx(subject.l1, abs=0.01)
