"""The real recordings: the UE-ADL forward reaches (40 right, 2 left) against the database's
own processing, and the pyomeca C3D/TRC fixtures through the whole pipeline."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from reachlab.analysis import load_trial
from reachlab.arm import Subject
from reachlab.io import MarkerData, read_markers
from reachlab.io.markers import resolve_landmarks
from reachlab.summary import summarise_condition

_spec = importlib.util.spec_from_file_location(
    "bench_ue_adl_agreement", Path(__file__).resolve().parents[2] / "bench" / "ue_adl_agreement.py"
)
agreement_bench = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(agreement_bench)


@pytest.fixture(scope="module")
def agreement(shared_data):
    return agreement_bench.measure(shared_data / "ue_adl", "R", documented=False)


@pytest.fixture(scope="module")
def left_agreement(shared_data):
    return agreement_bench.measure(
        shared_data / "ue_adl_left", "L", marker_map=agreement_bench.LEFT_MAP, documented=False
    )


def _brief(figures: dict) -> str:
    return json.dumps({k: v for k, v in figures.items() if k not in ("trials", "per_participant")})


def _database_processing_is_identified(figures: dict) -> None:
    """Their Finger Velocity column is our raw fingertip's speed after a 4th-order ~2.2 Hz
    zero-phase low-pass, to a fraction of a percent, and their rows end at ~5 % of its peak:
    what onset_rule="ue-adl" reproduces (their README says 10 Hz and 3 %)."""
    db = figures["database"]
    assert db["cutoff_hz_range"][0] >= 2.1 and db["cutoff_hz_range"][1] <= 2.4
    assert db["fit_residual_max"] < 0.01
    for level in db["first_last_row_level_median"]:
        assert 0.04 <= level <= 0.06


@pytest.mark.slow
def test_ue_adl_agreement_with_the_database(agreement):
    print("\nUE-ADL agreement, right arm:", _brief(agreement))  # quoted in the closing note
    assert agreement["n_trials"] == 40
    _database_processing_is_identified(agreement)
    # the targets, with the database's own rule
    assert agreement["median_md_rel_diff"] <= 0.03
    assert agreement["median_speed_r"] >= 0.98
    assert agreement["min_speed_r"] >= 0.9
    # every outlier (MD off by > 5 % or r < 0.98) carries a note on its bounds
    assert agreement["outliers"] and agreement["unexplained"] == []
    # elbow range: our planar shoulder-elbow-fingertip angle vs their ISB elbow flexion (3-D,
    # humerus/forearm frames).  It must track theirs across trials and be of the same size;
    # ours is smaller (measured median ratio 0.82): the fingertip line and epicondyle-midpoint elbow
    # differ from the ISB segment axes.
    assert agreement["elbow_range_r"] >= 0.8
    assert 0.7 <= agreement["median_elbow_range_ratio"] <= 1.05
    # the reaches are close to planar, in a near-vertical plane
    assert agreement["median_plane_variance"] >= 0.99
    assert agreement["median_plane_tilt_deg"] <= 25.0


@pytest.mark.slow
def test_ue_adl_left_arm_agreement_with_the_database(left_agreement):
    print("\nUE-ADL agreement, left arm:", _brief(left_agreement))
    assert left_agreement["n_trials"] == 2
    _database_processing_is_identified(left_agreement)
    assert left_agreement["min_speed_r"] >= 0.9
    assert left_agreement["median_speed_r"] >= 0.98
    # both shared left reaches have ambiguous bounds (speed back at the level near them, or
    # lingering at it), where the database's rows sit 3-6 frames from the 5 % crossing: each
    # is an outlier the notes explain
    assert left_agreement["max_md_rel_diff"] <= 0.1
    assert left_agreement["unexplained"] == []


def test_the_paper_rule_stays_the_default(shared_data):
    folder = shared_data / "ue_adl" / "ADL003"
    static = folder / "ADL003_static.csv"
    paper = load_trial(folder / "ADL003FR3.csv", static=static)
    db = load_trial(folder / "ADL003FR3.csv", static=static, onset_rule="ue-adl")
    assert paper.onset_rule == "paper" and paper.threshold == 0.05
    assert db.features.md > paper.features.md  # the database's smoother speed spreads the bounds
    # a two-stage acceleration: two speed peaks, flagged under either rule
    assert any("2 speed peaks within the movement" in n for n in paper.notes)
    assert any(n.startswith("ambiguous onset") for n in db.notes)
    assert not any(n.startswith("ambiguous") for n in paper.notes)


def test_carried_landmarks_give_the_tape_measured_segment_lengths(shared_data):
    """Independent check of the static-trial reconstruction (Kabsch-carried RGTH, epicondyles,
    styloids) against the segment lengths measured on the participants."""
    lengths = agreement_bench.segment_agreement(shared_data / "ue_adl")
    print(
        "\nsegment lengths vs tape:",
        json.dumps({k: v for k, v in lengths.items() if k != "subjects"}),
    )
    assert lengths["n_subjects"] == 8
    assert abs(lengths["median_upper_arm_ratio"] - 1) <= 0.05
    assert abs(lengths["median_lower_arm_ratio"] - 1) <= 0.05
    # landmark vs tape conventions differ per subject; none is off by more than a quarter
    assert abs(lengths["worst_upper_arm_ratio"] - 1) <= 0.25
    assert abs(lengths["worst_lower_arm_ratio"] - 1) <= 0.25


@pytest.mark.slow
def test_ue_adl_subject_summary_and_lengths(shared_data):
    folder = shared_data / "ue_adl" / "ADL005"
    static = folder / "ADL005_static.csv"
    subject = Subject.from_anthropometry(90.0, 1.93)
    trials = [
        load_trial(p, static=static, subject=subject) for p in sorted(folder.glob("ADL005FR?.csv"))
    ]
    assert len(trials) == 5
    for tr in trials:
        f = tr.features
        assert 0.5 < f.md < 2.5 and 0.2 < f.pv < 2.0 and 0.2 < f.tpv < 0.8
        assert f.end_x > 0.3  # a forward reach ends in front of the shoulder
        # measured lengths within 20 % of the anthropometric ones (subjects.csv: 330/260 mm)
        assert tr.segment_lengths["upper_arm"] == pytest.approx(subject.l1, rel=0.2)
        assert 0 <= tr.theta0[1] <= np.pi
        json.dumps(tr.to_dict(), allow_nan=False)
    summary = summarise_condition(trials)
    assert summary.variable_error < 0.1  # five reaches to one target end within centimetres
    assert summary.consistency_index is not None and summary.consistency_index < 0.2


def _left_only(data):
    keep = [i for i, lab in enumerate(data.labels) if not lab.startswith("R")]
    return MarkerData(
        [data.labels[i] for i in keep], data.positions[:, keep], data.rate, data.source, data.fmt
    )


def test_left_arm_labels_are_detected_without_mixing_sides(shared_data):
    folder = shared_data / "ue_adl" / "ADL001"
    trial = read_markers(folder / "ADL001FR1.csv")
    static = read_markers(folder / "ADL001_static.csv")
    found = resolve_landmarks(_left_only(trial), _left_only(static))
    assert found["shoulder"].spec == "LGTH@LSHO" and found["finger"].spec == "LFTP"
    assert found["elbow"].method == "rigid:LUAR"
    right = resolve_landmarks(trial, static)
    assert right["finger"].spec == "RFTP"  # both sides present: the right arm


def test_c3d_and_trc_fixtures_analyse(shared_data, pyomeca_trc):
    c3d = load_trial(shared_data / "formats" / "pyomeca_markers_analogs.c3d")
    assert c3d.marker_map["shoulder"].startswith("ACRO_tip")
    assert c3d.marker_map["elbow"].startswith("EPICl+EPICm")
    assert c3d.marker_map["finger"].startswith("INDEX")
    assert 0.2 < c3d.segment_lengths["upper_arm"] < 0.4
    assert 0.3 < c3d.segment_lengths["forearm_hand"] < 0.6
    # a 3-D box lift is not planar: the plane holds less of the variance than a reach's
    assert c3d.plane["variance_explained"] < 0.99
    # the TRC fixture holds the C3D's Z-up coordinates, not OpenSim's Y up: its axis is given
    # (the excerpt's header claims 652 frames for its 93 rows: a corrected copy is read)
    trc = load_trial(pyomeca_trc, up="z")
    assert trc.fmt == "trc" and trc.n_frames == 93
    json.dumps(c3d.to_dict(), allow_nan=False)
    json.dumps(trc.to_dict(), allow_nan=False)
