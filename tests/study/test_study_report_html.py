"""The study report's HTML (reachlab.report.html_report): every user-given value is text, never
markup, and the only scripts are the page's own two, carrying the nonce a policy can require."""

from __future__ import annotations

import json
from html.parser import HTMLParser

from reachlab.costs import COST_NAMES
from reachlab.report import html_report

HOSTILE = '<img src=x onerror="alert(1)"></script><script>alert(2)</script>'


class Tags(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.tags: list[tuple[str, dict[str, str | None]]] = []
        self.text: list[str] = []
        self.script_text: list[str] = []
        self._in: str | None = None

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.tags.append((tag, dict(attrs)))
        self._in = tag

    def handle_endtag(self, tag: str) -> None:
        self._in = None

    def handle_data(self, data: str) -> None:
        (self.script_text if self._in == "script" else self.text).append(data)


def _result(name: str) -> dict:
    """The aggregate's keys the report reads, for one subject called ``name``."""
    share = 1 / len(COST_NAMES)
    return {
        "contributions": {name: dict.fromkeys(COST_NAMES, share)},
        "delta_paths_cm2": {"hand_jerk": {"mean": 2.0, "sd": None, "n": 1}},
        "table3_error_cm": {name: 1.5},
        "table2": {"md": {"by_condition": {name: {"mean": 1.0, "sd": 0.0, "n": 1}}, "anova": None}},
        "recovery": {
            "typical_recovered": 1,
            "typical_total": 1,
            "median_max_abs_difference_pp": 0.5,
            "missed": 0,
            "missed_fitting_as_well_as_truth": 0,
        },
    }


def test_hostile_names_are_text_and_scripts_carry_the_nonce() -> None:
    page = html_report(_result(HOSTILE), title="study " + HOSTILE, nonce="n0nce")
    parsed = Tags()
    parsed.feed(page)
    names = [tag for tag, _ in parsed.tags]
    assert "img" not in names
    scripts = [attrs for tag, attrs in parsed.tags if tag == "script"]
    runnable = [a for a in scripts if a.get("type") != "application/json"]
    assert len(runnable) == 2 and all(a.get("nonce") == "n0nce" for a in runnable)
    assert len(scripts) - len(runnable) == 3  # one JSON block per figure, never executed
    text = "".join(parsed.text)
    # title, h1, Table 3, contributions, Table 2's condition column: each shown as written
    assert text.count(HOSTILE) == 5
    # The figures' data keep the name as data (and close no script element early).
    figures = [json.loads(t) for t in parsed.script_text if t.lstrip().startswith("{")]
    assert len(figures) == 3
    assert figures[0]["data"][0]["x"] == [HOSTILE] and figures[2]["data"][0]["x"] == [HOSTILE]


def test_the_cli_report_without_a_nonce_is_escaped_too() -> None:
    # write_report (reachlab study --report) has no policy to satisfy: no nonce attribute.
    parsed = Tags()
    parsed.feed(html_report(_result(HOSTILE)))
    assert "img" not in [tag for tag, _ in parsed.tags]
    scripts = [attrs for tag, attrs in parsed.tags if tag == "script"]
    assert len(scripts) == 5 and not any("nonce" in a for a in scripts)
