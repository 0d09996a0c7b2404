"""What the dashboard's figures and pages show, read in headless chromium (issue 24, first
point): the recorded trials of each condition drawn beside the fitted path also when the trials
were grouped by start posture; one readable job status; the subjects' counts after a creation;
the job's parameters as a definition list that does not widen the page, subjects by name;
Table 2 of the report inside its card; Δpaths error bars not below 0; a stored mix to three
digits; Fig. 9 of one condition compact; the subject form without pre-filled values.

Content: a tiny synthetic subject uploaded through the API without condition labels (its
trials form start-posture groups); IOC, compare and study jobs inserted as rows whose payloads
are the library's own objects, so no solve runs here.  Screenshots at 1400 px go to
test-artifacts/screenshots/."""

from __future__ import annotations

import re

import numpy as np
import pytest

from reachlab.aggregate import aggregate
from reachlab.compare import PARAMETERS
from reachlab.costs import COST_NAMES
from reachlab.ioc.result import IocResult
from tests.browser.conftest import ARTIFACTS
from tests.browser.test_dashboard_polish import _insert, _study_subject, drawn, goto, solves
from tests.tiny_subject import tiny_study

pytestmark = [pytest.mark.browser, pytest.mark.service]

__all__ = ["solves"]  # the module fixture, shared with the polish test

WIDTH = 1400


def shot(pg, name: str) -> None:
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    pg.screenshot(path=str(ARTIFACTS / f"day-{name}.png"), full_page=True)


def page_width(pg) -> int:
    return pg.evaluate("() => document.documentElement.scrollWidth")


def all_drawn_by_the_bundle(pg) -> None:
    """Every trace of every drawn figure is of a type the loaded bundle has, and each one
    with data is drawn."""
    missing = pg.evaluate(
        """() => { const have = Object.keys(Plotly.PlotSchema.get().traces); const out = [];
        for (const gd of document.querySelectorAll('.js-plotly-plot'))
          gd._fullData.forEach((t, i) => {
            const n = (gd.data[i].y || gd.data[i].x || []).length;
            if (!have.includes(t.type) || (n && t.visible === false))
              out.push([gd.id, t.type, t.name]);
          });
        return out; }"""
    )
    assert missing == [], missing


def _grouped_ioc(condition_trials: dict[str, list[int]], paths: dict[str, list]) -> dict:
    """An IOC result over posture groups, stopped at its evaluation cap (not an optimum)."""
    share = np.full(len(COST_NAMES), 1 / len(COST_NAMES))
    out = IocResult(
        cost_names=COST_NAMES,
        weights=share,
        phi=0.02,
        status="not_converged",
        status_detail="stopped at the evaluation cap (4 evaluations)",
        method="bilevel",
        metric="phi1",
        n_solves=8,
        wall_time_s=3.0,
        outer_iterations=4,
        contributions=dict.fromkeys(condition_trials, share),
        fitted={c: {"hand": paths[c]} for c in condition_trials},
        e_cart=dict.fromkeys(condition_trials, 0.01),
        e_curv=dict.fromkeys(condition_trials, 0.005),
    ).to_dict()
    return {**out, "condition_trials": condition_trials}


def _one_condition_compare(solve) -> dict:
    hand = solve.hand.tolist()
    params = {p: float(getattr(solve.features, p) or 0.0) for p in PARAMETERS}
    return {
        "models": ["hybrid"],
        "conditions": ["P1"],
        "target": "bar",
        "measured": {"P1": {"mean_path": hand, "parameters": params}},
        "predicted": {"hybrid": {"P1": {"hand": hand, "converged": True, "parameters": params}}},
        "delta_paths": {"hybrid": {"P1": 1e-4}},
        "delta_paths_mean_cm2": {"hybrid": 1.0},
        "parameters": {},
        "bar_costs": {},
    }


def test_what_the_pages_show(page, service, solves, tmp_path):
    pg, console = page
    api = service.client()
    url = service.env["REACHLAB_DATABASE_URL"]
    assert pg.viewport_size["width"] == WIDTH

    # --- a subject whose six trials carry no label: two start-posture groups
    tiny = tiny_study(tmp_path)
    rec = tiny["record"]
    mix = {"weights": {"energy": 0.1 + 0.2, "angle_acceleration": 0.7000000000000001}}
    subject = api.post(
        "/subjects",
        json={"name": "day-grouped", "mass": rec["mass"], "height": rec["height"],
              "attributes": {"generating_mix": mix}},
    ).json()  # fmt: skip
    for path, _ in tiny["files"]:
        r = api.post(
            "/trials",
            data={"subject_id": str(subject["id"])},
            files={"file": (path.name, path.read_bytes())},
        )
        assert r.status_code == 201, r.text
    trials = api.get("/trials", params={"subject_id": subject["id"]}).json()["items"]
    assert all(not t["condition"] for t in trials)
    groups: dict[str, list[int]] = {}
    for t in trials:
        groups.setdefault(t["condition_used"], []).append(t["id"])
    assert len(groups) == 2 and all(len(v) == 3 for v in groups.values()), groups
    fitted = {c: solves[c].hand.tolist() for c in groups}
    many_ids = list(range(1, 400))  # a long parameter list: wraps, never widens the page
    ioc_id = _insert(
        url, "ioc", subject["id"], [("ioc", _grouped_ioc(groups, fitted))],
        params={"method": "bilevel", "max_evaluations": 4, "trial_ids": many_ids,
                "costs": list(COST_NAMES)},
        outcome="not_converged",
        outcome_detail="IOC not_converged: stopped at the evaluation cap (4 evaluations)",
    )  # fmt: skip

    # --- the IOC job's page: Fig. 5C draws every recorded trial of each group in grey
    # (Plotly's basic partial bundle: a quarter of the full one's bytes)
    with pg.expect_response(re.compile(r"/static/vendor/plotly-basic-[\d.]+\.min\.js$")) as got:
        goto(pg, f"#/jobs/{ioc_id}")
    assert len(got.value.body()) < 1_500_000
    pg.wait_for_selector("#job-result[data-ready='1']")
    drawn(pg, "#fig-fit")
    pg.wait_for_function(
        "() => document.getElementById('fig-fit').data.some((t) => t.name === 'measured')"
    )
    per_panel = pg.evaluate(
        """() => { const out = {};
        for (const t of document.getElementById('fig-fit').data)
          if (t.name === 'measured') out[t.xaxis] = (out[t.xaxis] || 0) + 1;
        return out; }"""
    )
    conds = list(groups)  # the panels follow the result's conditions
    want = {("x" if i == 0 else f"x{i + 1}"): len(groups[c]) for i, c in enumerate(conds)}
    assert per_panel == want, (per_panel, groups)
    # one status: no "succeeded" beside "not converged", and "not converged" said once
    head = pg.locator("#main .head-row")
    assert head.locator(".badge").count() == 1
    assert "not converged" in head.inner_text() and "succeeded" not in head.inner_text()
    said = re.findall(r"not converged", pg.inner_text("#main"), flags=re.IGNORECASE)
    assert len(said) == 1, pg.inner_text("#main")
    assert "evaluation cap" in pg.inner_text("#job-outcome")
    assert pg.locator("#ioc-not-converged").count() == 0
    # the subject by name, the parameters as a definition list inside the window
    assert pg.inner_text("#job-subject") == "day-grouped"
    assert pg.locator("#job-params dt").all_inner_texts()[:2] == ["method", "max evaluations"]
    assert pg.inner_text("#job-params dd[data-param=trial_ids]") == "399: #1–#399"
    assert pg.inner_text("#ioc-status").startswith("stopped before an optimum")
    assert page_width(pg) <= WIDTH, page_width(pg)
    all_drawn_by_the_bundle(pg)
    shot(pg, "ioc-grouped")

    # --- the jobs list: one status badge per row
    goto(pg, "#/jobs?kind=ioc")
    row = pg.locator(f"#jobs-table tr:has(a[href='#/jobs/{ioc_id}'])").first
    row.wait_for()
    assert row.locator(".badge").count() == 1 and "succeeded" not in row.inner_text()
    assert page_width(pg) <= WIDTH, page_width(pg)
    shot(pg, "jobs")

    # --- subjects: the stored mix to three digits; a new subject counted, its trials 0
    goto(pg, "#/subjects")
    row = pg.locator("table.data tbody tr", has_text="day-grouped")
    row.wait_for()
    text = row.inner_text()
    assert "energy: 0.3" in text and "angle_acceleration: 0.7" in text, text
    assert "0.30000000000000004" not in text and "0.7000000000000001" not in text, text
    for name in ("mass", "height"):
        box = pg.locator(f"#subject-form input[name={name}]")
        assert box.input_value() == "" and box.get_attribute("placeholder"), name
        assert box.get_attribute("required") is not None, name
    pg.fill("#subject-form input[name=name]", "day-new")
    pg.click("#subject-form button[type=submit]")  # mass and height missing: not sent
    assert pg.evaluate("() => document.querySelector('#subject-form').checkValidity()") is False
    assert not any(s["name"] == "day-new" for s in api.get("/subjects").json()["items"])
    pg.fill("#subject-form input[name=mass]", "64.5")
    pg.fill("#subject-form input[name=height]", "1.68")
    pg.click("#subject-form button[type=submit]")
    pg.wait_for_selector("#subject-msg .notice")
    total = api.get("/subjects").json()["total"]
    assert f"{total} of {total} subjects" in pg.inner_text("#main"), pg.inner_text("#main")
    new = pg.locator("table.data tbody tr", has_text="day-new")
    assert new.locator("[data-trials-of]").inner_text() == "0"
    assert page_width(pg) <= WIDTH, page_width(pg)
    shot(pg, "subjects")

    # --- a comparison of one condition: Fig. 9 in one short row of panels
    one_cond = _one_condition_compare(solves["P1"])
    cmp_id = _insert(url, "compare", subject["id"], [("compare", one_cond)])
    goto(pg, f"#/jobs/{cmp_id}?view=params")
    pg.wait_for_selector("#job-result[data-ready='1']")
    drawn(pg, "#fig9-params")
    # no cost along the bar computed: no tab that would open on nothing
    tabs = pg.inner_text("#job-result .tabs")
    assert "hand paths" in tabs and "cost along the bar" not in tabs, tabs
    size = pg.evaluate("() => document.getElementById('fig9-params')._fullLayout.height")
    assert size <= 400, size
    assert page_width(pg) <= WIDTH, page_width(pg)
    all_drawn_by_the_bundle(pg)
    shot(pg, "compare-fig9-one-condition")

    for view in ("paths", "dpaths", "profiles"):  # the other tabs, with the same bundle
        goto(pg, f"#/jobs/{cmp_id}?view={view}")
        pg.wait_for_selector("#job-result[data-ready='1']")
        pg.wait_for_function(
            "() => [...document.querySelectorAll('#compare-view .plot')]"
            ".every((g) => g.querySelector('.main-svg'))"
        )
        all_drawn_by_the_bundle(pg)
        assert page_width(pg) <= WIDTH, (view, page_width(pg))
        shot(pg, f"compare-{view}")
    # a trial's own page
    goto(pg, f"#/trials/{trials[0]['id']}")
    pg.wait_for_function(
        "() => document.querySelectorAll('.plot').length"
        " && [...document.querySelectorAll('.plot')].every((g) => g.querySelector('.main-svg'))"
    )
    all_drawn_by_the_bundle(pg)
    assert page_width(pg) <= WIDTH, page_width(pg)
    shot(pg, "trial")

    # the other pages: lists, the launch forms, across subjects (no horizontal scroll)
    for name, hash_ in (
        ("trials", f"#/trials?subject_id={subject['id']}"),
        ("launch-ioc", "#/jobs?launch=ioc"),
        ("launch-study", "#/jobs?launch=study"),
        ("across-subjects", "#/study"),
    ):
        goto(pg, hash_)
        pg.wait_for_load_state("networkidle")
        assert page_width(pg) <= WIDTH, (name, page_width(pg))
        shot(pg, name)
    # the launch form leaves the target to the trials' task unless one is chosen
    goto(pg, "#/jobs?launch=ioc")
    target = pg.locator("#form-ioc [data-param=target] select")
    assert target.input_value() == "" and "trials' task" in pg.inner_text("#form-ioc")

    # --- a study whose Δpaths spread more than their mean: the error bars stop at 0
    per_subject = {f"S{k + 1}": _study_subject(solves, k, 0.01, False, 0.02) for k in range(3)}
    agg = aggregate(per_subject)
    for v in agg["delta_paths_cm2"].values():
        v["sd"] = 3 * v["mean"]
    study_id = _insert(url, "study", None, [("aggregate", agg)])
    goto(pg, f"#/jobs/{study_id}")
    pg.wait_for_selector("#job-result[data-ready='1']")
    drawn(pg, "#fig8-study")
    low = pg.evaluate("() => document.getElementById('fig8-study')._fullLayout.yaxis.range[0]")
    assert low >= 0, low
    assert page_width(pg) <= WIDTH, page_width(pg)
    all_drawn_by_the_bundle(pg)
    shot(pg, "study")
    pg.goto(f"/jobs/{study_id}/report.html")
    pg.wait_for_function("() => document.querySelectorAll('.js-plotly-plot .main-svg').length")
    lows = pg.evaluate(
        "() => [...document.querySelectorAll('.js-plotly-plot')]"
        ".map((g) => g._fullLayout.yaxis.range[0])"
    )
    assert min(lows) >= 0, lows

    # --- the report of one subject (no ANOVA): Table 2 inside its card, the reason said once
    one = aggregate({"S1": _study_subject(solves, 0, 0.01, False, 0.02)})
    assert all(e["anova"] is None for e in one["table2"].values())
    one_id = _insert(url, "study", None, [("aggregate", one)])
    pg.goto(f"/jobs/{one_id}/report.html")
    pg.wait_for_function("() => document.querySelectorAll('.js-plotly-plot .main-svg').length")
    fits = pg.evaluate(
        """() => [...document.querySelectorAll('section.card')]
        .filter((s) => s.querySelector('table')).map((s) => [
          s.querySelector('h2').textContent,
          s.querySelector('table').getBoundingClientRect().right,
          s.getBoundingClientRect().right])"""
    )
    assert len(fits) >= 4 and all(t <= card + 0.5 for _, t, card in fits), fits
    body = pg.inner_text("body")
    assert body.count("too few subjects per posture") == 1, body
    assert page_width(pg) <= WIDTH, page_width(pg)
    shot(pg, "report-one-subject")

    assert console.unexpected() == [], console.errors
