"""Which files of a folder ``reachlab remote upload`` sends, with their condition and arm from
the folder's layout, read here first as the service will read them; a UE-ADL subject from its
``subjects.csv``.  Nothing here talks to the service."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from reachlab.errors import ReachlabError
from reachlab_client.client import TRIAL_SUFFIXES, RemoteError

# The layouts a folder upload knows (shared/data/README.md): UE-ADL's participant folders, each
# reach ADLxxxFRn.csv (right arm) or ADLxxxFLn.csv (left arm) beside ADLxxx_static.csv, with the
# database's processed output ADLxxxFRnangles.csv (not a recording) and a subjects.csv one
# folder up; synthetic studies (study.json, TRC/C3D); any folder of recordings.
PROCESSED = re.compile(r"angles$", re.IGNORECASE)
UE_ADL_REACH = re.compile(r"^(?P<participant>ADL\d+)(?P<code>F[RL])\d+$", re.IGNORECASE)


@dataclass
class FolderPlan:
    """What a folder upload sends: each trial with its condition and arm (from the layout,
    None: the service's rule), the static trial, and the files it leaves out, with why."""

    trials: list[Path]
    static: Path | None
    task: str | None = None  # "point" for UE-ADL (its reaches touch a target: no bar)
    conditions: dict[Path, str | None] = field(default_factory=dict)
    arms: dict[Path, str | None] = field(default_factory=dict)
    skipped: list[tuple[Path, str]] = field(default_factory=list)


def folder_plan(folder: Path, static: Path | None = None) -> FolderPlan:
    """The folder's recordings (module doc: the layouts), nothing read or sent yet."""
    if not folder.is_dir():
        raise RemoteError(f"{folder} is not a folder")
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in TRIAL_SUFFIXES)
    skipped = [(p, "processed output of the database, not a recording") for p in files
               if PROCESSED.search(p.stem)]  # fmt: skip
    statics = [p for p in files if "static" in p.stem.lower()]
    if static is None and len(statics) > 1:
        raise RemoteError(
            f"{folder} has {len(statics)} static trials ({', '.join(p.name for p in statics)}): "
            "name the one to use with --static"
        )
    static = static or (statics[0] if statics else None)
    left_out = {p for p, _ in skipped} | set(statics)
    trials = [p for p in files if p not in left_out and p != static]
    if not trials:
        raise RemoteError(f"{folder} has no trial files ({', '.join(TRIAL_SUFFIXES)})")
    plan = FolderPlan(trials, static, skipped=skipped)
    for p in trials:
        m = UE_ADL_REACH.match(p.stem)
        plan.conditions[p] = m["code"].upper() if m else None
        plan.arms[p] = ({"FR": "right", "FL": "left"}[m["code"].upper()]) if m else None
        if m:
            plan.task = "point"
    return plan


def validate_plan(plan: FolderPlan, mass: float | None, height: float | None) -> list[str]:
    """Each trial read here as the service will read it: the problems, one line a file (empty:
    every file can be sent)."""
    from reachlab.analysis import load_trial
    from reachlab.arm import Subject

    # the reading does not depend on the body size beyond the bar's place: a typical adult
    subject = Subject.from_anthropometry(mass or 70.0, height or 1.76)
    problems = []
    for path in plan.trials:
        try:
            load_trial(path, static=plan.static, subject=subject, arm=plan.arms.get(path))
        except ReachlabError as exc:
            text = str(exc)
            problems.append(text if path.name in text else f"{path.name}: {text}")
    return problems


def subjects_csv_record(csv_path: Path, name: str) -> dict[str, Any] | None:
    """The subject ``name`` of a UE-ADL ``subjects.csv``, as the service's subject body: mass,
    height, and the rest (age, sex, both sides' tape measures) in its attributes."""
    import csv

    with csv_path.open(newline="") as fh:
        for row in csv.DictReader(fh):
            if row.get("participant") != name:
                continue
            try:
                mass, height = float(row["mass_kg"]), float(row["height_m"])
            except (KeyError, ValueError) as exc:
                raise RemoteError(f"{csv_path}: {name} has no usable mass_kg/height_m") from exc
            tape = {
                side: {part: float(row[f"{side}_{part}_mm"]) for part in ("upper_arm", "lower_arm")
                       if row.get(f"{side}_{part}_mm")}
                for side in ("left", "right")
            }  # fmt: skip
            extra = {k: row[k] for k in ("age_years", "sex", "handedness_score", "start_hand")
                     if row.get(k)}  # fmt: skip
            out: dict[str, Any] = {
                "name": name, "mass": mass, "height": height,
                "attributes": {**extra, "tape_mm": tape, "source": csv_path.name},
            }  # fmt: skip
            # each side's upper arm as taped (a left-arm reach uses the left one); the tape's
            # lower arm stops at the wrist, so forearm+hand stays the anthropometric estimate
            for side, key in (("right", "upper_arm_length"), ("left", "left_upper_arm_length")):
                if "upper_arm" in tape[side]:
                    out[key] = tape[side]["upper_arm"] / 1000
            return out
    return None
