"""Alembic is the only way the schema is made: models and migrations must not drift."""

from __future__ import annotations

import json
from datetime import UTC, datetime

import pytest
from alembic import command
from alembic.config import Config
from sqlalchemy import create_engine, inspect, select, text

from backend.models import Base
from tests.service.conftest import ROOT, create_pg_database, drop_pg_database


def _config(url: str) -> Config:
    cfg = Config(str(ROOT / "alembic.ini"))
    cfg.attributes["url"] = url
    cfg.attributes["configure_logger"] = False
    return cfg


@pytest.mark.service
@pytest.mark.parametrize("backend", ["postgresql", "sqlite"])
def test_upgrade_check_downgrade(backend: str, tmp_path) -> None:
    if backend == "postgresql":
        name, url = create_pg_database()
    else:
        name, url = None, f"sqlite:///{tmp_path / 'm.sqlite'}"
    try:
        cfg = _config(url)
        command.upgrade(cfg, "0001")
        _add_rows_before_attributes(url)
        command.upgrade(cfg, "head")
        _check_attributes_of_earlier_rows(url)
        command.check(cfg)  # raises when the models need a migration the folder lacks
        engine = create_engine(url)
        tables = set(inspect(engine).get_table_names())
        assert set(Base.metadata.tables) <= tables
        uniques = {
            tuple(u["column_names"]) for u in inspect(engine).get_unique_constraints("results")
        }
        assert ("job_id", "part") in uniques  # duplicates impossible, not just unlikely
        engine.dispose()
        command.downgrade(cfg, "base")
        engine = create_engine(url)
        assert set(inspect(engine).get_table_names()) <= {"alembic_version"}
        engine.dispose()
        command.upgrade(cfg, "head")
    finally:
        if name:
            drop_pg_database(name)


# How backend/demo.py kept a synthetic subject's generating mix before revision 0002.
LEGACY_MIX = {"weights": {"angle_acceleration": 0.1, "energy": 1.0}, "atypical": False}
LEGACY_NOTES = "synthetic (reachlab synth); generating mix " + json.dumps(LEGACY_MIX)


def _add_rows_before_attributes(url: str) -> None:
    engine = create_engine(url)
    with engine.begin() as conn:
        for name, notes in (("before", "a subject of 0001"), ("S01", LEGACY_NOTES)):
            conn.execute(
                text(
                    "INSERT INTO subjects (name, mass, height, notes, created_at, updated_at) "
                    "VALUES (:name, 70, 1.7, :notes, :now, :now)"
                ),
                {"name": name, "notes": notes, "now": datetime.now(UTC)},
            )
    engine.dispose()


def _check_attributes_of_earlier_rows(url: str) -> None:
    """Rows made before 0002 get {} (the server default); a demo subject's mix, kept in its notes
    until then, moves to its attributes (its notes stay as they were)."""
    subjects = Base.metadata.tables["subjects"]
    engine = create_engine(url)
    with engine.connect() as conn:
        rows = dict(conn.execute(select(subjects.c.name, subjects.c.attributes)).all())
        notes = conn.scalar(select(subjects.c.notes).where(subjects.c.name == "S01"))
    engine.dispose()
    assert rows == {
        "before": {},
        "S01": {"source": "reachlab synth", "generating_mix": LEGACY_MIX},
    }
    assert notes == LEGACY_NOTES
