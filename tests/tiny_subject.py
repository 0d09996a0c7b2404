"""A tiny synthetic subject for the service and browser tests of the assessment: two postures x
three trials of ``reachlab.synth`` (TRC files), and its upload through the API."""

from __future__ import annotations

from pathlib import Path
from typing import Any


def tiny_study(folder: Path) -> dict[str, Any]:
    """{"record": the subject's manifest record, "files": [(path, condition), ...]}."""
    from reachlab.synth import write_study

    manifest = write_study(folder, n_subjects=1, trials=3, postures=("P1", "P2"), nodes=12)
    files = [(folder / t["file"], t["condition"]) for t in manifest["trials"]]
    return {"record": manifest["subjects"][0], "files": files}


def analysed_by_condition(tiny: dict[str, Any], subject: Any) -> dict[str, list[dict]]:
    """The tiny subject's trials read as the CLI reads them, stored analyses by condition."""
    from reachlab.analysis import load_trial

    trials: dict[str, list[dict]] = {}
    for path, cond in tiny["files"]:
        trial = load_trial(path.read_bytes(), filename=path.name, subject=subject)
        trials.setdefault(cond, []).append(trial.to_dict())
    return trials


def upload_tiny(
    client: Any, tiny: dict[str, Any], name: str = "tiny", *, generating: bool = False
) -> int:
    """The subject and its trials (each labelled with its posture) through the API; its id.
    ``generating``: with its generating mix in its attributes (a study checks the recovery)."""
    rec = tiny["record"]
    body = {"name": name, "mass": rec["mass"], "height": rec["height"]}
    if generating:
        body["attributes"] = {"generating_mix": {"weights": rec["weights"]}}
    subject = client.post("/subjects", json=body).json()
    for path, condition in tiny["files"]:
        r = client.post(
            "/trials",
            data={"subject_id": str(subject["id"]), "condition": condition},
            files={"file": (path.name, path.read_bytes())},
        )
        assert r.status_code == 201, r.text
    return subject["id"]


def point_reaches(
    folder: Path, record: dict[str, Any], ends: dict[str, tuple[float, float]], trials: int = 2
) -> list[tuple[Path, str]]:
    """Reaches of the tiny subject to point targets, no bar: from each condition's start
    posture (P1, P2, ...) to its end point (shoulder frame, m), a minimum-jerk course in joint
    angles drawn as ``reachlab.synth`` draws its markers (TRC files).  [(path, condition)]."""
    import numpy as np

    from reachlab.arm import POSTURES, Subject, inverse_kinematics
    from reachlab.features import min_jerk
    from reachlab.io import write_trc
    from reachlab.synth import MARKERS, RATE_HZ, REST_S, markers_from_angles

    subject = Subject.from_anthropometry(record["mass"], record["height"])
    rng = np.random.default_rng(24)
    out = []
    for condition, end in ends.items():
        start, stop = POSTURES[condition].theta, np.array(inverse_kinematics(subject, *end))
        for k in range(trials):
            s = min_jerk(np.linspace(0.0, 1.0, round(0.7 * RATE_HZ) + 1))[:, None]
            theta = start + s * (stop - start)
            rest = round(REST_S * RATE_HZ)
            theta = np.vstack(
                [np.repeat(theta[:1], rest, 0), theta, np.repeat(theta[-1:], rest, 0)]
            )
            path = folder / f"point_{condition}_{k + 1}.trc"
            write_trc(
                path, list(MARKERS), markers_from_angles(subject, theta, rng, up="y") / 1e3, RATE_HZ
            )
            out.append((path, condition))
    return out
