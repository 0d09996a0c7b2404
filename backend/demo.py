"""Demo data for the embedded service (``python -m backend.demo``, run by scripts/serve.sh).

For now: the UE-ADL forward reaches of two participants from ``../shared/data/ue_adl`` (skipped
when that folder is absent).  ``load_demo`` is the one entry point; extend it (e.g. with the
synthetic study) without changing its signature.
"""

from __future__ import annotations

import csv
import logging
import sys
from pathlib import Path

from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.db import new_session
from backend.models import Subject, Trial
from backend.routes.trials import build_trial

log = logging.getLogger("reachlab.demo")
ROOT = Path(__file__).resolve().parents[1]
UE_ADL = ROOT.parent / "shared" / "data" / "ue_adl"
DEMO_PARTICIPANTS = ("ADL001", "ADL002")


def _load_ue_adl(session: Session, folder: Path, participants: tuple[str, ...]) -> dict[str, int]:
    loaded = {"subjects": 0, "trials": 0}
    if not (folder / "subjects.csv").is_file():
        log.warning("no UE-ADL data at %s: skipping that demo set", folder)
        return loaded
    with open(folder / "subjects.csv", newline="") as fh:
        rows = {r["participant"]: r for r in csv.DictReader(fh)}
    for name in participants:
        row = rows.get(name)
        if row is None or session.scalar(select(Subject.id).where(Subject.name == name)):
            continue  # unknown, or loaded by an earlier run
        subject = Subject(
            name=name,
            mass=float(row["mass_kg"]),
            height=float(row["height_m"]),
            upper_arm_length=float(row["right_upper_arm_mm"]) / 1000.0,
            notes=f"UE-ADL database (SFSU, MIT licence), {row['sex']}, {row['age_years']} y",
        )
        session.add(subject)
        session.flush()
        static_path = folder / name / f"{name}_static.csv"
        static = (static_path.read_bytes(), static_path.name) if static_path.is_file() else None
        for path in sorted((folder / name).glob(f"{name}FR[0-9].csv")):
            trial: Trial = build_trial(
                subject, path.read_bytes(), path.name, static=static, condition="FR"
            )
            session.add(trial)
            loaded["trials"] += 1
        session.commit()
        loaded["subjects"] += 1
    return loaded


def load_demo(session: Session | None = None) -> dict[str, int]:
    """Loads the demo data once (idempotent); returns how many subjects and trials were added."""
    if session is None:
        with new_session() as own:
            return load_demo(own)
    return _load_ue_adl(session, UE_ADL, DEMO_PARTICIPANTS)


if __name__ == "__main__":
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    counts = load_demo()
    sys.stdout.write(
        f"demo data: {counts['subjects']} new subjects, {counts['trials']} new trials\n"
    )
