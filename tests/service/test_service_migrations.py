"""Alembic is the only way the schema is made: models and migrations must not drift."""

from __future__ import annotations

import pytest
from alembic import command
from alembic.config import Config
from sqlalchemy import create_engine, inspect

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
        command.upgrade(cfg, "head")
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
