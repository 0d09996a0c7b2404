"""A view's figures are on the screen before Plotly has started (real service, headless
chromium): each is first a still SVG drawn from the same traces (frontend/preview.js), and
Plotly's interactive figure replaces it.  Plotly's bundle is held back here until the previews
have been read, as a loaded machine holds it back for seconds."""

from __future__ import annotations

import re

import pytest

from tests.browser.test_assessment_view import tiny
from tests.tiny_subject import upload_tiny

pytestmark = pytest.mark.slow
__all__ = ["tiny"]  # the module fixture, shared with the assessment test


def test_trial_figures_are_previewed_then_drawn_by_plotly(page, service, tiny) -> None:
    subject = upload_tiny(service.client(), tiny, "tiny-preview")
    pg, console = page
    api = service.client()
    trial = api.get("/trials", params={"subject_id": subject, "limit": 1}).json()["items"][0]
    hand = api.get(f"/trials/{trial['id']}").json()["analysis"]["trajectory"]["hand"]

    held = []  # Plotly's request, answered once the previews have been looked at
    pg.route(re.compile(r"/static/(vendor/)?plotly"), lambda route: held.append(route))
    pg.goto(f"/#/trials/{trial['id']}", wait_until="commit")
    pg.wait_for_selector("#fig-stick .plot-preview")
    pg.wait_for_selector("#fig-path .plot-preview")
    assert held, "Plotly was not even asked for"
    assert pg.locator(".main-svg").count() == 0  # none of this is Plotly's

    # the stick figure's first trace, the fingertip path: one point per sample of the trial's
    paths = pg.eval_on_selector_all(
        "#fig-stick .plot-preview path", "ps => ps.map(p => p.getAttribute('d'))"
    )
    points = [len(re.findall(r"[ML]", d)) for d in paths]
    assert points[0] == len(hand), (points, len(hand))
    # axes with numbered ticks and their titles, inside the card (never wider than it)
    text = pg.eval_on_selector("#fig-stick .plot-preview", "s => s.textContent")
    assert "x forward (m)" in text and "y up (m)" in text and "0.2" in text, text
    card, drawn = pg.eval_on_selector(
        "#fig-stick", "g => [g.clientWidth, g.querySelector('svg').getBoundingClientRect().width]"
    )
    assert drawn <= card + 0.5, (drawn, card)

    for route in held:
        route.continue_()
    pg.wait_for_selector("#fig-stick .main-svg")
    pg.wait_for_function(
        "() => [...document.querySelectorAll('.plot')].every((g) => g.querySelector('.main-svg'))"
    )
    assert pg.locator(".plot-preview").count() == 0  # each replaced by its figure
    assert console.unexpected() == [], console.errors
