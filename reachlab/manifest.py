"""Study manifests: the ``study.json`` of a synthetic study (``reachlab synth``), or one made
from the UE-ADL database's layout (``subjects.csv`` + ``ADLxxx/ADLxxxFRn.csv``)."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

from reachlab.errors import ParameterError


def ue_adl_manifest(data_dir: str | Path) -> dict[str, Any]:
    """A study manifest for the UE-ADL layout (``subjects.csv`` + ``ADLxxx/ADLxxxFRn.csv``).

    Each participant's forward reaches form one condition, read with the participant's static
    trial: the right-arm ones ("FR"), or the left-arm ones ("FL", read as the left arm, mirrored)
    for a participant without right-arm reaches.  The model arm's segment lengths are measured
    from the markers of the arm that moved; the tape measures of that arm (subjects.csv has both
    sides') are kept in the record as ``tape_mm``.
    """
    root = Path(data_dir).resolve()
    subjects, trials = [], []
    with (root / "subjects.csv").open(newline="") as fh:
        for row in csv.DictReader(fh):
            name = row["participant"]
            static = root / name / f"{name}_static.csv"
            side, code = "right", "FR"
            reaches = sorted((root / name).glob(f"{name}FR[0-9].csv"))
            if not reaches:
                side, code = "left", "FL"
                reaches = sorted((root / name).glob(f"{name}FL[0-9].csv"))
            if not reaches:
                continue
            subjects.append(
                {
                    "name": name,
                    "mass": float(row["mass_kg"]),
                    "height": float(row["height_m"]),
                    "lengths": "measured",
                    "arm": side,
                    "tape_mm": {
                        part: float(row[f"{side}_{part}_mm"])
                        for part in ("upper_arm", "lower_arm")
                        if row.get(f"{side}_{part}_mm")
                    },
                }
            )
            trials += [
                {
                    "file": str(f),
                    "static": str(static),
                    "subject": name,
                    "condition": code,
                    "trial": k + 1,
                    "arm": side,
                }
                for k, f in enumerate(reaches)
            ]
    if not subjects:
        raise ParameterError(f"{root}: no UE-ADL participants with forward-reach trials")
    # the reaches touch a target on the table: point targets, no bar
    return {"format": "vicon_csv", "source": str(root), "subjects": subjects, "trials": trials,
            "task": "point"}  # fmt: skip


def load_manifest(study_dir: str | Path) -> dict[str, Any]:
    """``study.json`` of a synthetic study, or a manifest made for the UE-ADL layout."""
    root = Path(study_dir)
    if (root / "study.json").is_file():
        return json.loads((root / "study.json").read_text())
    if (root / "subjects.csv").is_file():
        return ue_adl_manifest(root)
    raise ParameterError(
        f"{root}: neither a study.json manifest (write one with `reachlab synth`) nor the UE-ADL "
        "layout (subjects.csv and ADLxxx folders)"
    )
