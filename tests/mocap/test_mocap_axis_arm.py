"""The lab's vertical axis per format, and the arm that moved (issues 11 §1 and 15).

Truth: a synthetic reach known in closed form (mocap_synth) drawn in a Z-up lab (X to the right,
Y forward) and turned into OpenSim's Y-up convention; the UE-ADL left-arm reaches with the
database's own processing; ``reachlab synth`` right reaches and their mirror images.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from mocap_synth import reach_markers, synthetic_reach

from reachlab.analysis import MIN_PATH, MIN_PEAK_SPEED, analyse_landmarks, load_trial
from reachlab.cli import main
from reachlab.errors import InputError, ParameterError
from reachlab.io import read_markers, write_c3d, write_trc
from reachlab.io.vertical import c3d_up, from_z_up, normalise_axis
from reachlab.manifest import load_manifest

REACH = synthetic_reach(tilt_deg=6.0, yaw_deg=0.0)  # Y forward, Z up: the Z-up lab of from_z_up
LABELS, POS_Z = reach_markers(REACH)
POS_Y = from_z_up(POS_Z, "y")


def _reference():
    series = {"shoulder": REACH["shoulder"], "elbow": REACH["elbow"], "finger": REACH["finger"]}
    return analyse_landmarks(series, REACH["rate"], up="z")[0]


def _vicon_csv(path: Path, labels: list[str], pos: np.ndarray, rate: float) -> Path:
    n = len(pos)
    head = [
        "Trajectories",
        f"{rate:g}",
        ",," + ",".join(f"S01:{lab},," for lab in labels).rstrip(","),
        "Frame,Sub Frame," + ",".join("X,Y,Z" for _ in labels),
        ",," + ",".join("mm,mm,mm" for _ in labels),
    ]
    rows = [f"{i + 1},0," + ",".join(f"{v:.6f}" for v in pos[i].ravel() * 1e3) for i in range(n)]
    path.write_text("\n".join(head + rows) + "\n")
    return path


def _plain_csv(path: Path, labels: list[str], pos: np.ndarray, rate: float, up: str | None):
    cols = ["time"] + [f"{lab}_{c}" for lab in labels for c in "xyz"]
    lines = ["# units: m"] + ([f"# up: {up}"] if up else []) + [",".join(cols)]
    for i in range(len(pos)):
        lines.append(f"{i / rate:.4f}," + ",".join(f"{v:.7f}" for v in pos[i].ravel()))
    path.write_text("\n".join(lines) + "\n")
    return path


def _write(fmt: str, tmp_path: Path, convention: str, declare: bool = True) -> Path:
    """The reach in ``convention`` ("z" or "y") in a file of ``fmt``; C3D and plain CSV say
    their axis in the file unless ``declare`` is False."""
    pos = POS_Z if convention == "z" else POS_Y
    name = tmp_path / f"reach_{convention}.{'csv' if 'csv' in fmt else fmt}"
    if fmt == "trc":
        return write_trc(name, LABELS, pos, 100.0)
    if fmt == "c3d":
        return write_c3d(name, LABELS, pos, 100.0, up=convention if declare else "z")
    if fmt == "vicon_csv":
        return _vicon_csv(name, LABELS, pos, 100.0)
    return _plain_csv(name, LABELS, pos, 100.0, convention if declare else None)


# the format's own convention, the axis and why it reports, and a file of the other convention
NATIVE = {
    "trc": ("y", "+y", "OpenSim"),
    "c3d": ("z", "+z", "Y_SCREEN"),
    "vicon_csv": ("z", "+z", "Vicon Nexus"),
    "csv": ("z", "+z", "plain CSV"),
}


def _same_reach(result, reference) -> None:
    np.testing.assert_allclose(result.theta0, reference.theta0, atol=1e-4)
    np.testing.assert_allclose(result.hand[[0, -1]], reference.hand[[0, -1]], atol=1e-4)
    assert result.features.md == pytest.approx(reference.features.md, abs=1e-3)
    assert result.features.mv_deg == pytest.approx(reference.features.mv_deg, abs=0.05)


@pytest.mark.parametrize("fmt", list(NATIVE))
def test_each_format_reads_its_convention_and_is_told_the_other(fmt, tmp_path):
    reference = _reference()
    native, axis, why = NATIVE[fmt]
    other = "y" if native == "z" else "z"
    # the format's convention, not declared: its default, said with the reason
    own = load_trial(_write(fmt, tmp_path, native, declare=False))
    assert own.to_dict()["vertical"]["axis"] == axis and why in own.vertical["why"]
    _same_reach(own, reference)
    # the other convention, given by the caller
    given = load_trial(_write(fmt, tmp_path, other, declare=False), up=other)
    assert given.to_dict()["vertical"] == {"axis": f"+{other}", "why": "given by the caller"}
    _same_reach(given, reference)
    path = _write(fmt, tmp_path, other, declare=False)
    if other == "y":  # Y-up content under a Z default: the plane is horizontal, refused
        with pytest.raises(InputError) as info:
            load_trial(path)
        message = str(info.value)
        assert path.name in message and "set the vertical axis: up='y'" in message
        assert "--up" not in message and "from vertical" in message
    else:
        # Z-up content in a TRC: its forward axis Y lies in the (vertical) movement plane, so
        # the markers cannot show the mistake; the analysis says which axis it used and why
        wrong = load_trial(path)
        assert wrong.vertical["axis"] == "+y" and "OpenSim" in wrong.vertical["why"]


@pytest.mark.parametrize("fmt", ["c3d", "csv"])
def test_a_declared_axis_is_read_from_the_file(fmt, tmp_path):
    result = load_trial(_write(fmt, tmp_path, "y", declare=True))
    assert result.vertical["axis"] == "+y"
    assert ("Y_SCREEN" if fmt == "c3d" else "# up: y") in result.vertical["why"]
    _same_reach(result, _reference())


def test_axis_conventions_in_the_readers(tmp_path, shared_data):
    assert read_markers(shared_data / "formats" / "pyomeca_markers_analogs.c3d").up == "+z"
    assert c3d_up({}, "x.c3d")[0] == "+z"  # no POINT:Y_SCREEN
    assert c3d_up({"Y_SCREEN": {"value": ["+Y"]}}, "x.c3d")[0] == "+y"
    assert normalise_axis(" -Y ") == "-y"
    with pytest.raises(InputError):
        normalise_axis("up")


def _synth(out: Path, *extra: str) -> dict:
    args = ["synth", str(out), "--subjects", "1", "--trials", "2", "--postures", "P1,P4"]
    assert main([*args, "--seed", "3", "--model", "hybrid", *extra]) == 0
    return json.loads((out / "study.json").read_text())


def _ioc(out: Path, manifest: dict, capsys, *extra: str) -> dict:
    subj = manifest["subjects"][0]
    files = [str(out / t["file"]) for t in manifest["trials"]]
    code = main(
        ["ioc", "--trials", *files, "--height", str(subj["height"]), "--mass", str(subj["mass"]),
         "--method", "fast", "--costs", "angle_acceleration,energy", "--json", *extra]
    )  # fmt: skip
    captured = capsys.readouterr()
    assert code == 0, captured.err
    return json.loads(captured.out)


@pytest.fixture(scope="module")
def synth_studies(tmp_path_factory) -> dict[str, tuple[Path, dict]]:
    """The same seed written Y up (OpenSim, TRC's default), Z up, and as a left-arm reach."""
    root = tmp_path_factory.mktemp("axis_arm")
    out = {}
    for name, extra in {
        "y": ("--up", "y"),
        "z": ("--up", "z"),
        "left": ("--arm", "left"),
    }.items():
        out[name] = (root / name, _synth(root / name, *extra))
    return out


def _trials(study: tuple[Path, dict], **kw):
    out, manifest = study
    return [load_trial(out / t["file"], **kw) for t in manifest["trials"]]


@pytest.mark.slow
def test_y_up_and_z_up_studies_give_the_same_science(synth_studies, capsys):
    (ydir, ym), (zdir, zm) = synth_studies["y"], synth_studies["z"]
    assert ym["up"] == "y" and zm["up"] == "z"
    y_trials = _trials(synth_studies["y"])  # TRC's default: OpenSim, Y up
    z_trials = _trials(synth_studies["z"], up="z")
    for a, b in zip(y_trials, z_trials, strict=True):
        np.testing.assert_allclose(a.theta0, b.theta0, atol=1e-6)
        np.testing.assert_allclose(a.hand[-1], b.hand[-1], atol=1e-6)
    # the start postures fall in their own postures' groups
    from reachlab.ioc import nearest_posture

    assert [nearest_posture(t.theta0) for t in y_trials] == [t["condition"] for t in ym["trials"]]
    y_ioc = _ioc(ydir, ym, capsys)
    z_ioc = _ioc(zdir, zm, capsys, "--up", "z")
    for name, share in y_ioc["mean_contributions"].items():
        assert share == pytest.approx(z_ioc["mean_contributions"][name], abs=1e-3)
    # the generating mix (hybrid: energy and angle acceleration) is what both recover
    truth = np.mean([o["contributions"]["energy"] for o in ym["subjects"][0]["optimal"].values()])
    assert y_ioc["mean_contributions"]["energy"] == pytest.approx(truth, abs=0.1)
    # Y-up files read as Z up (the defect): refused, not analysed
    with pytest.raises(InputError, match="up='y'"):
        load_trial(ydir / ym["trials"][0]["file"], up="z")


@pytest.mark.slow
def test_a_mirrored_left_reach_is_the_right_reach_it_was_made_from(synth_studies, capsys):
    right, left = synth_studies["y"], synth_studies["left"]
    assert left[1]["arm"] == "left"
    r_trials, l_trials = _trials(right), _trials(left)
    for r, lt in zip(r_trials, l_trials, strict=True):
        assert lt.arm["side"] == "left" and lt.arm["mirrored"] and r.arm["side"] == "right"
        assert lt.to_dict()["arm"]["mirrored"] is True
        assert any("left arm analysed" in n and "mirrored" in n for n in lt.notes)
        assert lt.marker_map["finger"].startswith("LFTP")
        for key, value in r.features.to_dict().items():
            assert lt.features.to_dict()[key] == pytest.approx(value, rel=1e-6, abs=1e-9), key
        np.testing.assert_allclose(lt.theta, r.theta, atol=1e-7)
        assert lt.segment_lengths["upper_arm"] == pytest.approx(r.segment_lengths["upper_arm"])
        # the plane is reported in the recording's own frame: the right one's, Z (lateral in
        # OpenSim's convention) reversed
        for key in ("x_axis", "y_axis"):
            np.testing.assert_allclose(
                np.asarray(lt.plane[key]) * [1, 1, -1], r.plane[key], atol=1e-2
            )
    r_ioc, l_ioc = _ioc(*right, capsys), _ioc(*left, capsys)
    for name, share in r_ioc["mean_contributions"].items():
        assert l_ioc["mean_contributions"][name] == pytest.approx(share, abs=1e-3)
    # forcing the resting right arm: refused, with the figures
    out, manifest = left
    with pytest.raises(InputError, match=r"nothing reaches.*m/s"):
        load_trial(out / manifest["trials"][0]["file"], arm="right")


LEFT = ("ADL009", "ADL010")


@pytest.mark.parametrize("name", LEFT)
def test_ue_adl_left_reach_is_the_left_arm_mirrored(name, shared_data):
    folder = shared_data / "ue_adl_left" / name
    reach, static = folder / f"{name}FL1.csv", folder / f"{name}_static.csv"
    result = load_trial(reach, static=static, threshold=0.03)
    arm = result.to_dict()["arm"]
    assert arm["side"] == "left" and arm["mirrored"] is True and "left arm moved" in arm["why"]
    assert any("left arm analysed" in n and "mirrored" in n for n in result.notes)
    assert result.marker_map["finger"].startswith("LFTP")
    # a reach, not the resting arm of the issue (peak 0.02 m/s, 1 cm path, sIPC 0.77) ...
    assert result.features.pv > 0.4 and result.features.cd > 0.15
    assert result.features.end_x > 0.3  # ... that ends in front of the shoulder
    # the database's own processing of the same (left) arm: its finger-velocity profile
    ref = np.genfromtxt(folder / f"{name}FL1angles.csv", delimiter=",", names=True)
    v_ref = np.asarray(ref["Finger_Velocity"], dtype=float)
    s = np.linspace(0.0, 1.0, len(result.finger_speed_lab))
    v_ref = np.interp(s, np.linspace(0.0, 1.0, len(v_ref)), v_ref)
    assert np.corrcoef(result.finger_speed_lab, v_ref)[0, 1] > 0.9
    # the resting right arm, forced: refused with its figures, never turned into features
    with pytest.raises(InputError) as info:
        load_trial(reach, static=static, arm="right")
    message = str(info.value)
    assert reach.name in message and "nothing reaches" in message and "m/s" in message
    assert f"{MIN_PEAK_SPEED:g} m/s" in message and f"{100 * MIN_PATH:g} cm" in message


def test_ue_adl_left_study_manifest_uses_the_left_arm(shared_data):
    manifest = load_manifest(shared_data / "ue_adl_left")
    assert [s["name"] for s in manifest["subjects"]] == list(LEFT)
    for record in manifest["subjects"]:
        assert record["arm"] == "left" and record["tape_mm"]["upper_arm"] > 200
    assert {t["condition"] for t in manifest["trials"]} == {"FL"}
    assert all(t["arm"] == "left" for t in manifest["trials"])


def test_cli_up_and_arm(shared_data, tmp_path, capsys):
    folder = shared_data / "ue_adl_left" / "ADL010"
    args = ["analyze", str(folder / "ADL010FL1.csv"), "--static", str(folder / "ADL010_static.csv")]
    assert main([*args, "--json", "--up", "z"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["vertical"]["why"] == "given by the caller" and out["arm"]["side"] == "left"
    assert main([*args, "--arm", "right"]) == 2
    err = capsys.readouterr().err
    assert "ADL010FL1.csv" in err and "nothing reaches" in err
    with pytest.raises(ParameterError):
        load_trial(folder / "ADL010FL1.csv", arm="both")


def test_marker_map_side_and_horizontal_plane_subject(shared_data):
    folder = shared_data / "ue_adl_left" / "ADL010"
    mapped = load_trial(
        folder / "ADL010FL1.csv",
        static=folder / "ADL010_static.csv",
        marker_map="shoulder=LSHO,elbow=LLEP+LMEP@LUAR,finger=LFTP",
    )
    assert mapped.arm["side"] == "left" and mapped.arm["mirrored"] and "LFTP" in mapped.arm["why"]
    # Text S2's horizontal-plane variant: expected by a horizontal subject, refused otherwise
    from reachlab.arm import Subject

    flat = synthetic_reach(tilt_deg=90.0, yaw_deg=30.0)
    series = {k: flat[k] for k in ("shoulder", "elbow", "finger")}
    subject = Subject.from_anthropometry(70.0, 1.76, plane="horizontal")
    ok, _ = analyse_landmarks(series, 100.0, up="z", subject=subject)
    assert ok.plane["horizontal"]
    with pytest.raises(InputError, match="90° from vertical"):
        analyse_landmarks(series, 100.0, up="z", source="flat.trc")
    # a vertical reach given to a horizontal subject: the lab axis along its normal is the fix
    upright = {k: REACH[k] for k in ("shoulder", "elbow", "finger")}
    with pytest.raises(InputError, match=r"needs it horizontal.*up='x'"):
        analyse_landmarks(upright, 100.0, up="z", subject=subject)
