"""A design job launched from the dashboard's form and drawn by its view (real service, headless
chromium): the recommended design, the paper's beside it, the two figures, the ranking."""

from __future__ import annotations

import pytest

pytestmark = pytest.mark.slow


def test_design_from_the_form(page, service) -> None:
    pg, console = page
    pg.set_default_timeout(120_000)  # the machine running the tests may be heavily loaded
    pg.goto("/#/jobs?launch=design")
    pg.wait_for_selector("#form-design")
    pg.fill("#design-shoulder-deg", "-90, -60")
    pg.fill("#design-elbow-deg", "105, 135")
    pg.fill("#design-budget", "6")
    pg.fill("#design-conditions", "2")
    pg.fill("#design-noise-mm", "2")
    pg.click("#launch-button")  # the rivals left empty: the server's default pair
    pg.click("#launched-link")
    pg.wait_for_selector("#job-result[data-ready='1']")
    rec = pg.inner_text("#design-recommended")
    assert "× " in rec and "predicted interval width" in rec, rec
    assert "P1 (θ1 0°" in pg.inner_text("#design-paper")
    for fig in ("#fig-design-workspace", "#fig-design-paths"):
        pg.wait_for_selector(f"{fig} .main-svg")
    rows = pg.locator("#design-ranking table tr").count()
    assert rows == 1 + 4  # the header and the four candidates
    assert console.unexpected() == [], console.errors
