"""CSV exports a spreadsheet opens as data: a text cell that would start a formula (= + - @,
tab, CR: OWASP's CSV injection list) gets a leading single quote; numbers stay numbers."""

from __future__ import annotations

import csv
import io

import pytest

from backend.tidy import FEATURE_COLUMNS, to_csv
from reachlab.costs import COST_NAMES
from reachlab.report.tables import csv_tables
from reachlab.tables import FORMULA_START, csv_text, spreadsheet_safe

HOSTILE = ['=HYPERLINK("http://x","y")', "+1+2", "-2+3", "@SUM(A1:A9)", "\tx", "\rx"]


def _cells(text: str) -> list[list[str]]:
    return list(csv.reader(io.StringIO(text)))


def _is_formula(cell: str) -> bool:
    return cell.startswith(FORMULA_START) and not _is_number(cell)


def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


@pytest.mark.parametrize("value", HOSTILE)
def test_a_formula_is_text(value: str) -> None:
    assert spreadsheet_safe(value) == "'" + value
    (row,) = _cells(csv_text(["a"], [[value]]))[1:]
    assert row == ["'" + value]


def test_plain_text_and_numbers_unchanged() -> None:
    for value in ("P1", "ADL001", "a=b", "x-1", "", None, -1.5, 3, 0.0):
        assert spreadsheet_safe(value) == value
    assert _cells(csv_text(["x"], [[-1.5]]))[1] == ["-1.5"]  # a negative number is a number


def test_study_tables_neutralise_user_text() -> None:
    """Subject names and condition labels from users, through the report's CSV tables."""
    stats = {"mean": -0.25, "sd": 0.1, "n": 3}
    result = {
        "table2": {"duration": {"by_condition": {c: stats for c in HOSTILE}, "anova": None}},
        "table3_error_cm": dict.fromkeys(HOSTILE, 1.5),
        "contributions": {s: dict.fromkeys(COST_NAMES, 0.1) for s in HOSTILE},
        "delta_paths_cm2": {m: {"mean": -1.0, "sd": 0.5, "n": 2} for m in HOSTILE},
    }
    tables = csv_tables(result)
    for name, text in tables.items():
        rows = _cells(text)
        assert not [c for row in rows for c in row if _is_formula(c)], name
        firsts = {row[1] if name == "table2" else row[0] for row in rows[1:]}
        assert firsts == {"'" + v for v in HOSTILE}, name
    assert _cells(tables["table2"])[1][2] == "-0.25"  # the mean, still a number


def test_tidy_csv_neutralises_user_text() -> None:
    records = [
        {"job_id": 1, "part": "p", "subject_id": 2, "model": "hybrid", "condition": c,
         "feature": "duration", "measured": -0.5, "measured_sd": 0.1, "n_trials": 3,
         "predicted": 0.4, "converged": True, "solver_status": "ok"}
        for c in HOSTILE
    ]  # fmt: skip
    rows = _cells(to_csv("features", records))
    assert rows[0] == list(FEATURE_COLUMNS)
    col = rows[0].index("condition")
    assert [r[col] for r in rows[1:]] == ["'" + c for c in HOSTILE]
    assert not [c for row in rows for c in row if _is_formula(c)]
    assert rows[1][rows[0].index("measured")] == "-0.5"
