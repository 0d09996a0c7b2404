"""The study report's recovery section, one row per outcome: recovered / missed but not
identifiable / missed (and missed without a profile to tell), on mixes whose answers are known
by construction; the aggregate carries each subject's intervals and ranges for the dashboard."""

from __future__ import annotations

from html.parser import HTMLParser

from reachlab.aggregate import aggregate
from reachlab.report.html import html_report
from tests.study.test_study_identifiability import _subject

WIDE = {"energy": (0.44, 0.62), "angle_jerk": (0.0, 0.16)}


class Rows(HTMLParser):
    """The cells of the table with id recovery-outcomes."""

    def __init__(self) -> None:
        super().__init__()
        self.rows: list[list[str]] = []
        self._in_table = self._in_cell = False

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        if tag == "table" and dict(attrs).get("id") == "recovery-outcomes":
            self._in_table = True
        elif self._in_table and tag == "tr":
            self.rows.append([])
        elif self._in_table and tag == "td":
            self._in_cell = True
            self.rows[-1].append("")

    def handle_endtag(self, tag: str) -> None:
        self._in_cell = self._in_cell and tag != "td"
        self._in_table = self._in_table and tag != "table"

    def handle_data(self, data: str) -> None:
        if self._in_cell:
            self.rows[-1][-1] += data


def test_the_recovery_section_sorts_subjects_by_outcome() -> None:
    unprofiled = _subject(0.15, WIDE)
    del unprofiled["ioc"]["identifiability"]
    result = aggregate(
        {
            "S-rec": _subject(0.02, WIDE),  # 2 pp off: recovered
            "S-flat": _subject(0.15, WIDE),  # 15 pp off, the truth inside every range
            "S-miss": _subject(0.15, {}),  # 15 pp off, outside the ±1 pp ranges
            "S-open": unprofiled,  # 15 pp off, no profile: nothing says whether it could tell
        }
    )
    parser = Rows()
    parser.feed(html_report(result))
    rows = {r[0].split(" (")[0]: (int(r[1]), r[2]) for r in parser.rows if r}
    assert rows == {
        "recovered": (1, "S-rec"),
        "missed but not identifiable": (1, "S-flat"),
        "missed": (1, "S-miss"),
        "missed, identifiability not assessed": (1, "S-open"),
    }
    # the per-subject assessment the dashboard draws beside Fig. 6B
    assert set(result["contribution_intervals"]) == {"S-rec", "S-flat", "S-miss", "S-open"}
    assert result["identifiability"]["S-flat"]["energy"] == {"min": 0.44, "max": 0.62}
    assert "S-open" not in result["identifiability"]
